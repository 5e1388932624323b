"""Parameters: defaults, --config files and --set overrides, with clear errors for typos."""

from __future__ import annotations

import pytest

from mcplan.config import DEFAULTS_PATH, digest, load_config, load_yaml
from mcplan.errors import ConfigError


def test_defaults_have_every_stage_section():
    config = load_config()
    for section in ("model", "ingest", "contacts", "retarget", "postures", "transitions", "validate"):
        assert section in config, section


def test_config_file_and_set_override(tmp_path):
    defaults = tmp_path / "d.yaml"
    defaults.write_text("postures:\n  gain: 1.0\n  nested: {a: 1, b: 2}\nmodel:\n  friction: 0.5\n")
    override = tmp_path / "o.yaml"
    override.write_text("postures:\n  nested: {b: 5}\n")
    config = load_config(override, ["model.friction=0.8", "postures.gain=2"], defaults_path=defaults)
    assert config["postures"] == {"gain": 2, "nested": {"a": 1, "b": 5}}
    assert config["model"]["friction"] == pytest.approx(0.8)


def test_unknown_keys_are_errors(tmp_path):
    defaults = tmp_path / "d.yaml"
    defaults.write_text("postures:\n  gain: 1.0\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("postures:\n  gian: 2\n")
    with pytest.raises(ConfigError, match="unknown parameter 'postures.gian'"):
        load_config(bad, defaults_path=defaults)
    with pytest.raises(ConfigError, match="unknown parameter"):
        load_config(None, ["postures.gian=2"], defaults_path=defaults)
    with pytest.raises(ConfigError, match="stage.key=value"):
        load_config(None, ["gain"], defaults_path=defaults)


def test_invalid_yaml_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: 1\nb: [1, 2\nc: 3\n")
    with pytest.raises(ConfigError) as err:
        load_yaml(bad)
    message = str(err.value)
    assert str(bad) in message and (":2" in message or ":3" in message)


def test_digest_ignores_key_order_but_not_values():
    assert digest({"a": 1, "b": [1, 2]}) == digest({"b": [1, 2], "a": 1})
    assert digest({"a": 1}) != digest({"a": 1.5})


def test_defaults_file_is_documented():
    """Every parameter of a section carries a comment (inline, or on the lines just above it).

    Deeper lines (rows of a table parameter) are covered by their parameter's comment.
    """
    previous = ""
    for number, line in enumerate(DEFAULTS_PATH.read_text().splitlines(), 1):
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        is_parameter = indent == 2 and not stripped.startswith("#") and not stripped.endswith(":")
        if is_parameter:
            assert "#" in line or previous.startswith("#"), f"defaults.yaml:{number} has no comment: {line!r}"
        if stripped:
            previous = stripped
