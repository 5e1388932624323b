"""The command line as a user meets it: help, one-line errors with exit status 2, inspection."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd

from mcplan.artifacts import write_parquet
from mcplan.mcap_io import FoxgloveMcapWriter, frame_transform


def mcplan(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mcplan.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_help_lists_the_commands():
    result = mcplan("--help")
    assert result.returncode == 0
    for command in ("run", "stage", "ingest", "inspect", "synth"):
        assert command in result.stdout


def test_missing_demo_folder_is_one_line_exit_2(tmp_path):
    result = mcplan("stage", "contacts", tmp_path / "nowhere")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().count("\n") == 0
    assert "nowhere" in result.stderr and "demo folder not found" in result.stderr


def test_bad_set_override_is_one_line_exit_2(tmp_path):
    (tmp_path / "scene.yaml").write_text("human: {body_height: 1.7, obstacle: {size: [1, 1, 1]}}\n"
                                         "robot: {obstacle: {size: [1, 1, 0.25]}}\n")
    result = mcplan("stage", "contacts", tmp_path, "--set", "contacts.no_such_key=1")
    assert result.returncode == 2
    assert "unknown parameter 'contacts.no_such_key'" in result.stderr
    assert "Traceback" not in result.stderr


def test_scene_with_missing_key_names_file_and_key(tmp_path):
    (tmp_path / "scene.yaml").write_text("human: {body_height: 1.7}\nrobot: {obstacle: {size: [1, 1, 0.25]}}\n")
    result = mcplan("stage", "contacts", tmp_path)
    assert result.returncode == 2
    assert "scene.yaml" in result.stderr and "human.obstacle.size" in result.stderr


def test_inspect_parquet_and_mcap(tmp_path):
    path = tmp_path / "a.parquet"
    write_parquet(pd.DataFrame({"time_s": [0.0, 0.5, 1.0], "x": [1.0, 2.0, 4.0]}), path,
                  metadata={"stage": "ingest", "schema_version": "1.0"})
    result = mcplan("inspect", path)
    assert result.returncode == 0, result.stderr
    assert "rows: 3" in result.stdout and "stage" in result.stdout
    assert "max 4" in result.stdout

    mcap = tmp_path / "a.mcap"
    with FoxgloveMcapWriter(mcap) as writer:
        for i in range(5):
            writer.write("/tf", "foxglove.FrameTransforms", i * 0.25,
                         {"transforms": [frame_transform(i * 0.25, "world", "pelvis", (0, 0, 1), (1, 0, 0, 0))]})
    result = mcplan("inspect", mcap)
    assert result.returncode == 0, result.stderr
    assert "/tf" in result.stdout and "foxglove.FrameTransforms" in result.stdout and "5 messages" in result.stdout
    assert "1.000 s" in result.stdout


def test_inspect_garbage_file_is_one_line_exit_2(tmp_path):
    path = tmp_path / "broken.parquet"
    path.write_bytes(b"\x00garbage" * 10)
    result = mcplan("inspect", path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "broken.parquet" in result.stderr


def test_inspect_raw_recordings():
    from pathlib import Path

    demo = Path(__file__).resolve().parents[1] / "data" / "raw" / "table_climb_small"
    result = mcplan("inspect", demo / "optitrack.csv")
    assert result.returncode == 0, result.stderr
    assert "Motive CSV 1.23" in result.stdout and "100 Hz" in result.stdout and "LPatella" in result.stdout
    result = mcplan("inspect", demo / "xsens.mvnx")
    assert result.returncode == 0, result.stderr
    assert "MVNX 4" in result.stdout and "60 Hz" in result.stdout and "segments (23)" in result.stdout
