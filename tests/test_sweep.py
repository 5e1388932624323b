"""`mcplan sweep`: demos × obstacle heights over Dask worker processes, against a Prefect server."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from flows.sweep import summary_table
from mcplan.artifacts import read_manifest
from mcplan.commands.sweep import parse_heights
from mcplan.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "data" / "raw" / "table_climb_small"


def test_heights_are_parsed_and_checked():
    assert parse_heights("0.20, 0.25,0.31") == [0.20, 0.25, 0.31]
    for bad in ("", "0.2,x", "0.2,-0.1"):
        with pytest.raises(ConfigError):
            parse_heights(bad)


def test_summary_names_the_largest_height_that_validates():
    rows = [{"demo": "d", "height_m": h, "verdict": v, "last_stage": "validate", "error": None}
            for h, v in ((0.20, "pass"), (0.25, "pass"), (0.31, "fail"))]
    rows.append({"demo": "d", "height_m": 0.35, "verdict": "error", "last_stage": "retarget",
                 "error": "stage postures: C6 cannot be solved"})
    text = summary_table(rows)
    assert "d: largest height that validates: 0.250 m" in text
    assert "C6 cannot be solved" in text


@pytest.mark.slow
def test_sweep_runs_recording_stages_once_and_each_height_apart(tmp_path):
    env = {**os.environ, "CI": "true", "PREFECT_HOME": str(tmp_path / "prefect")}
    env.pop("PREFECT_API_URL", None)
    result = subprocess.run(
        [sys.executable, "-m", "mcplan.cli", "sweep", str(DEMO), "--obstacle-heights", "0.20,0.25",
         "--out", str(tmp_path / "out"), "--workers", "2", "--until", "retarget"],
        capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = [line.split() for line in result.stdout.splitlines() if line.startswith("table_climb_small ")]
    assert [(row[1], row[3]) for row in lines] == [("0.200", "retarget"), ("0.250", "retarget")]
    out = tmp_path / "out" / "table_climb_small"
    ingest = read_manifest(out / "ingest")
    for height in ("0.200", "0.250"):
        retarget = read_manifest(out / f"robot_h{height}" / "retarget")
        assert retarget["status"] == "ok"
        # both heights read the one ingest result
        assert retarget["inputs"]["ingest/xsens_segments.parquet"] == ingest["outputs"]["xsens_segments.parquet"]
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["contacts", "ingest", "robot_h0.200", "robot_h0.250"]
