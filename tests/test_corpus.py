"""The bad-input corpus (tests/helpers/corpus.py) through the command line.

Every corruption must end in one clear line naming the damaged file (and the
line or frame) with exit status 2 — no traceback — and leave the artifacts of
the earlier good run byte-identical, with no temporary folder behind.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import corpus
from mcplan.artifacts import read_manifest
from mcplan.cli import main as mcplan_main

CASES = corpus.cases()


def _snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    """A short good demo and the artifacts of its ingest and contacts stages."""
    root = tmp_path_factory.mktemp("corpus")
    demo = corpus.short_demo(root / "demo")
    out = root / "out"
    for stage in ("ingest", "contacts"):
        assert mcplan_main(["stage", stage, str(demo), "--out", str(out)]) == 0
    return demo, out, _snapshot(out)


def _damaged_copy(baseline, case, tmp_path) -> tuple[Path, Path]:
    """A copy of the good demo with the case's damage, and a copy of the good artifacts beside it."""
    demo, good_out, _ = baseline
    bad_demo, out = tmp_path / "demo", tmp_path / "out"
    shutil.copytree(demo, bad_demo)
    shutil.copytree(good_out, out)
    case.damage(bad_demo)
    return bad_demo, out


def test_corpus_is_large_and_distinct():
    assert len(CASES) >= 30
    assert len({c.name for c in CASES}) == len(CASES)
    assert {c.file for c in CASES} == {"xsens.mvnx", "optitrack.csv", "scene.yaml", "tags.csv"}


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_clear_error_and_leaves_artifacts_intact(baseline, case, tmp_path, capsys):
    good_snapshot = baseline[2]
    bad_demo, out = _damaged_copy(baseline, case, tmp_path)
    status = mcplan_main(["stage", case.stage, str(bad_demo), "--out", str(out), "--force"])
    err = capsys.readouterr().err
    if case.expect is None:  # a documented recovery: the stage runs and its summary records it
        assert status == 0, err
        key, value = case.recovery.split("=")
        summary = read_manifest(out / case.stage)["summary"]
        for part in key.split("."):
            summary = summary[part]
        assert str(summary) == value
        return
    assert status == 2, f"{case.name}: exit {status}, stderr {err!r}"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert case.file in lines[0] or case.stage in lines[0], lines[0]
    assert case.expect in lines[0], lines[0]
    assert _snapshot(out) == good_snapshot
    assert not [p for p in out.rglob(".*") if p.is_dir()], "a temporary folder was left behind"


@pytest.mark.slow  # a Prefect flow in a new process
@pytest.mark.parametrize("name", ["csv unknown unit", "mvnx NaN"])
def test_bad_input_through_mcplan_run_is_one_line_without_prefect_tracebacks(baseline, name, tmp_path):
    """The Prefect flow reports a user's error once, as the CLI's one line (its own copies are filtered)."""
    case = next(c for c in CASES if c.name == name)
    good_snapshot = baseline[2]
    bad_demo, out = _damaged_copy(baseline, case, tmp_path)
    env = {**os.environ, "CI": "true"}
    result = subprocess.run([sys.executable, "-m", "mcplan.cli", "run", str(bad_demo), "--out", str(out),
                             "--until", "contacts", "--force"], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr[-2000:]
    assert case.expect in lines[0] and case.file in lines[0]
    assert {k: v for k, v in _snapshot(out).items() if k != "report.html"} == good_snapshot
