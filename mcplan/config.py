"""Parameters: config/defaults.yaml, overridden by --config FILE and --set stage.key=value.

The effective parameters of a stage are a plain dict; their digest is part of
the stage's cache key, so changing one re-runs that stage and what follows.
"""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import yaml

from mcplan.errors import ConfigError

PROJECT_ROOT = Path(__file__).resolve().parents[1]
DEFAULTS_PATH = PROJECT_ROOT / "config" / "defaults.yaml"


def load_yaml(path: Path) -> dict:
    """Read a YAML mapping, turning every failure into one clear error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("file not found", file=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read: {exc}", file=path) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"invalid YAML: {problem}", file=path,
                          line=None if line is None else line + 1) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping at the top level", file=path)
    return data


def deep_merge(base: dict, override: dict, *, source: str, prefix: str = "") -> dict:
    """Merge ``override`` into a copy of ``base``; unknown keys are errors (typos must not pass silently)."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        dotted = f"{prefix}{key}"
        if key not in merged:
            raise ConfigError(f"unknown parameter '{dotted}'", file=source)
        if isinstance(merged[key], dict) and merged[key]:
            if not isinstance(value, dict):
                raise ConfigError(f"'{dotted}' must be a mapping", file=source)
            merged[key] = deep_merge(merged[key], value, source=source, prefix=dotted + ".")
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def parse_set(item: str) -> tuple[list[str], object]:
    """``stage.key=value`` -> (["stage", "key"], value parsed as YAML)."""
    if "=" not in item:
        raise ConfigError(f"--set expects stage.key=value, got '{item}'")
    key, raw = item.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if len(parts) < 2:
        raise ConfigError(f"--set expects stage.key=value, got '{item}'")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        raise ConfigError(f"--set {key}: cannot parse value '{raw}'") from None
    return parts, value


def load_config(config_file=None, sets=(), defaults_path: Path = DEFAULTS_PATH) -> dict:
    """The effective configuration: defaults, then a config file, then each --set."""
    config = load_yaml(defaults_path)
    if config_file:
        config = deep_merge(config, load_yaml(config_file), source=str(config_file))
    for item in sets or ():
        parts, value = parse_set(item)
        node = config
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"--set: unknown parameter '{'.'.join(parts)}'")
            node = node[part]
        if parts[-1] not in node:
            raise ConfigError(f"--set: unknown parameter '{'.'.join(parts)}'")
        node[parts[-1]] = value
    return config


def digest(obj) -> str:
    """A content digest of any JSON-able value (sorted keys, so order never matters)."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()
