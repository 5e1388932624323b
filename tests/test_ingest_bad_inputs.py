"""Bad inputs: one clear error naming the file and the line or frame — in the readers, and through the CLI
(exit status 2, one line, no traceback, nothing written, earlier artifacts byte-identical)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from mcplan.errors import McplanError
from stages.ingest.motive import read_motive_csv
from stages.ingest.mvnx import read_mvnx
from stages.runner import run_stage
from helpers.ingest_files import marker_columns, write_demo, write_motive, write_mvnx

ROOT = Path(__file__).resolve().parents[1]
PYTHON = ROOT / ".venv" / "bin" / "python"


def _good_mvnx(folder: Path) -> str:
    write_mvnx(folder / "good.mvnx", n_frames=6, rate=60.0)
    return (folder / "good.mvnx").read_text()


def _good_csv(folder: Path) -> str:
    rows = np.arange(5 * 6, dtype=float).reshape(5, 6) * 10.0
    write_motive(folder / "good.csv", marker_columns(["A", "B"]), rows)
    return (folder / "good.csv").read_bytes().decode()


def _nth(text: str, tag: str, n: int) -> tuple[int, int]:
    """Start and end of the text inside the n-th <tag>...</tag>."""
    start = -1
    for _ in range(n + 1):
        start = text.index(f"<{tag}>", start + 1)
    return start + len(tag) + 2, text.index(f"</{tag}>", start)


def _edit_value(text: str, tag: str, n: int, new_values) -> str:
    a, b = _nth(text, tag, n)
    values = text[a:b].split()
    return text[:a] + " ".join(new_values(values)) + text[b:]


def _line_of(text: str, needle: str) -> int:
    return text[: text.index(needle)].count("\n") + 1


def mvnx_cases(good: str) -> dict:
    """name -> (file bytes, expected message fragment, expected location regex)."""
    fourth_frame = _line_of(good, 'index="3"')
    first_frame = _line_of(good, 'type="identity"')
    lines = good.splitlines(keepends=True)
    truncated = "".join(lines[: len(lines) // 2])
    rng = np.random.default_rng(7)
    return {
        "mvnx_truncated": (truncated, "not a well-formed", rf":{len(lines) // 2 + 1}\b"),
        "mvnx_not_xml": ("this is a text file, not XML\n", "not a well-formed", r":1\b"),
        "mvnx_wrong_root": ('<?xml version="1.0"?>\n<html><body/></html>\n', "root element is <html>", r":2\b"),
        "mvnx_segment_count": (good.replace('segmentCount="23" torsoColor', 'segmentCount="22" torsoColor'),
                               "segment count mismatch", rf":{first_frame}\b"),
        "mvnx_non_numeric": (_edit_value(good, "position", 5, lambda v: ["abc"] + v[1:]),
                             "non-numeric value 'abc'", r":\d+, frame 2\b"),
        "mvnx_value_count": (_edit_value(good, "orientation", 6, lambda v: v[:-1]),
                             "wrong value count in <orientation>", rf":{fourth_frame}, frame 3\b"),
        "mvnx_nan": (_edit_value(good, "position", 4, lambda v: v[:2] + ["nan"] + v[3:]),
                     "non-finite value", r"frame 1\b"),
        "mvnx_inf": (_edit_value(good, "jointAngle", 0, lambda v: ["-inf"] + v[1:]), "non-finite value",
                     r"frame 0\b"),
        "mvnx_empty": ("", "not a well-formed", r":1\b"),
        "mvnx_binary": (rng.integers(0, 256, 2000, dtype=np.uint8).tobytes(), "not a well-formed", r":1\b"),
        "mvnx_frame_numbering": (good.replace('index="3"', 'index="2"'), "inconsistent frame numbering",
                                 r"frame 2\b"),
        "mvnx_no_frame_rate": (good.replace('frameRate="60"', ""), "frameRate is missing", r":\d+"),
    }


def csv_cases(good: str) -> dict:
    lines = good.split("\r\n")
    data_start = next(i for i, line in enumerate(lines) if line.startswith("Frame,")) + 1
    row = lambda i: lines[data_start + i]  # noqa: E731

    def with_row(i, new):
        out = list(lines)
        out[data_start + i] = new
        return "\r\n".join(out)

    duplicate = good.replace(",B,B,B", ",A,A,A").replace(",1,1,1,2,2,2", ",1,1,1,1,1,1")
    return {
        "csv_unknown_unit": (good.replace("Millimeters", "Inches"), "unknown length unit 'Inches'", r":1\b"),
        "csv_duplicate_key": (duplicate, "duplicate column key Marker/A/1/Position/X", rf":{data_start}\b"),
        "csv_header_only": (lines[0] + "\r\n", "no 'Frame,Time,...' header row", r":\d+"),
        "csv_non_numeric": (with_row(2, row(2).replace(row(2).split(",")[3], "12,5x")),
                            "", rf":{data_start + 3}\b"),
        "csv_frame_numbering": (with_row(3, "1" + row(3)[1:]), "inconsistent frame numbering",
                                rf":{data_start + 4}, frame 1\b"),
        "csv_truncated": (good[: good.rindex(",") - 3], "row has 7 cells, the header has 8", rf":{data_start + 5}\b"),
        "csv_inf": (with_row(1, row(1).replace(row(1).split(",")[4], "inf")), "non-finite value 'inf'",
                    rf":{data_start + 2}\b"),
        "csv_nan_text": (with_row(0, row(0).replace(row(0).split(",")[5], "NaN")), "non-finite value 'NaN'",
                         rf":{data_start + 1}\b"),
        "csv_empty": ("", "empty file", r":1\b"),
        "csv_binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)), "binary data", r":\d+"),
        "csv_not_motive": ("a,b,c\n1,2,3\n", "not a Motive CSV export", r":1\b"),
    }


# -- the readers -------------------------------------------------------------------

def _write(path: Path, content) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_bytes(content.encode())
    return path


@pytest.fixture(scope="module")
def goods(tmp_path_factory):
    folder = tmp_path_factory.mktemp("good")
    return _good_mvnx(folder), _good_csv(folder)


def test_at_least_fifteen_distinct_bad_inputs(goods):
    assert len(mvnx_cases(goods[0])) + len(csv_cases(goods[1])) >= 15


@pytest.mark.parametrize("case", ["mvnx_truncated", "mvnx_not_xml", "mvnx_wrong_root", "mvnx_segment_count",
                                  "mvnx_non_numeric", "mvnx_value_count", "mvnx_nan", "mvnx_inf", "mvnx_empty",
                                  "mvnx_binary", "mvnx_frame_numbering", "mvnx_no_frame_rate"])
def test_bad_mvnx_names_file_and_place(tmp_path, goods, case):
    content, fragment, where = mvnx_cases(goods[0])[case]
    path = _write(tmp_path / "rec.mvnx", content)
    with pytest.raises(McplanError) as err:
        read_mvnx(path)
    message = str(err.value)
    assert message.startswith(str(path)) and fragment in message
    assert re.search(where, message), message


@pytest.mark.parametrize("case", ["csv_unknown_unit", "csv_duplicate_key", "csv_header_only", "csv_non_numeric",
                                  "csv_frame_numbering", "csv_truncated", "csv_inf", "csv_nan_text", "csv_empty",
                                  "csv_binary", "csv_not_motive"])
def test_bad_csv_names_file_and_place(tmp_path, goods, case):
    content, fragment, where = csv_cases(goods[1])[case]
    path = _write(tmp_path / "take.csv", content)
    with pytest.raises(McplanError) as err:
        read_motive_csv(path)
    message = str(err.value)
    assert message.startswith(str(path)) and fragment in message
    assert re.search(where, message), message


# -- through the CLI, all cases at once (processes run side by side) ----------------------

def _tree_digest(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _run_all(commands: dict, parallel: int = 4) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    results, pending = {}, list(commands.items())
    running = {}
    while pending or running:
        while pending and len(running) < parallel:
            name, cmd = pending.pop(0)
            running[name] = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                             cwd=ROOT, env=env)
        name = next(iter(running))
        proc = running.pop(name)
        out, err = proc.communicate(timeout=120)
        results[name] = (proc.returncode, out, err)
    return results


SUBPROCESS_CASES = ("mvnx_value_count", "csv_binary", "demo_missing_scene", "demo_scene_missing_key")


def _main_in_process(argv: list[str]) -> tuple[int, str, str]:
    from mcplan.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _demo_cases(base: Path) -> dict:
    """name -> demo folder, each broken in one way."""
    cases = {}
    template = base / "template"
    write_demo(template, duration_s=3.0)

    def copy(name):
        folder = base / name
        shutil.copytree(template, folder)
        return folder

    (copy("demo_missing_scene") / "scene.yaml").unlink()
    folder = copy("demo_no_recordings")
    (folder / "xsens.mvnx").unlink()
    (folder / "optitrack.csv").unlink()
    folder = copy("demo_scene_missing_key")
    scene = yaml.safe_load((folder / "scene.yaml").read_text())
    del scene["human"]["xsens_to_obstacle"]["yaw_deg"]
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene))
    folder = copy("demo_table_marker_absent")
    scene = yaml.safe_load((folder / "scene.yaml").read_text())
    scene["human"]["obstacle"]["markers"][2] = "TableX"
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene))
    folder = copy("demo_bad_mvnx")
    text = (folder / "xsens.mvnx").read_text()
    (folder / "xsens.mvnx").write_text(_edit_value(text, "position", 40, lambda v: v[:-3]))
    cases.update({name: base / name for name in ("demo_missing_scene", "demo_no_recordings",
                                                  "demo_scene_missing_key", "demo_table_marker_absent",
                                                  "demo_bad_mvnx")})
    return template, cases


DEMO_EXPECT = {
    "demo_missing_scene": ("scene.yaml", "missing"),
    "demo_no_recordings": ("demo_no_recordings", "neither xsens.mvnx nor optitrack.csv"),
    "demo_scene_missing_key": ("scene.yaml", "missing key 'human.xsens_to_obstacle.yaw_deg'"),
    "demo_table_marker_absent": ("optitrack.csv", "table marker 'TableX'"),
    "demo_bad_mvnx": ("xsens.mvnx", "frame 37"),
}


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory, goods):
    base = tmp_path_factory.mktemp("cli")
    good_mvnx, good_csv = goods
    out_files = base / "out_files"
    # earlier good artifacts under the same output names the bad files would take
    _write(base / "ok" / "rec.mvnx", good_mvnx)
    _write(base / "ok" / "take.csv", good_csv)
    from mcplan.cli import main
    assert main(["ingest", str(base / "ok" / "rec.mvnx"), str(base / "ok" / "take.csv"), "--out", str(out_files)]) == 0
    commands = {}
    for name, (content, _, _) in {**mvnx_cases(good_mvnx), **csv_cases(good_csv)}.items():
        suffix = "rec.mvnx" if name.startswith("mvnx") else "take.csv"
        path = _write(base / name / suffix, content)
        commands[name] = [str(PYTHON), "-m", "mcplan.cli", "ingest", str(path), "--out", str(out_files)]
    template, demos = _demo_cases(base / "demos")
    out_demo = base / "out_demo"
    run_stage("ingest", template, out_root=out_demo)
    for name, folder in demos.items():
        commands[name] = [str(PYTHON), "-m", "mcplan.cli", "stage", "ingest", str(folder), "--out", str(out_demo)]
    before = {"files": _tree_digest(out_files), "demo": _tree_digest(out_demo)}
    # every case through the CLI entry point in this process; a few also as real processes
    results = {name: _main_in_process(cmd[3:]) for name, cmd in commands.items()}
    processes = _run_all({name: commands[name] for name in SUBPROCESS_CASES})
    results.update({f"{name} (process)": result for name, result in processes.items()})
    after = {"files": _tree_digest(out_files), "demo": _tree_digest(out_demo)}
    return results, before, after, {"files": out_files, "demo": out_demo}


@pytest.mark.slow  # cli_runs: every case through the CLI, four as real processes
def test_cli_bad_inputs_exit_2_with_one_line_and_no_traceback(cli_runs, goods):
    results, _, _, _ = cli_runs
    expected = {**{k: v[1] for k, v in mvnx_cases(goods[0]).items()},
                **{k: v[1] for k, v in csv_cases(goods[1]).items()},
                **{k: v[1] for k, v in DEMO_EXPECT.items()}}
    assert len(results) >= 25 + len(SUBPROCESS_CASES)
    for label, (rc, out, err) in results.items():
        name = label.split(" ")[0]
        lines = err.strip().splitlines()
        assert rc == 2, f"{label}: exit {rc}, stderr {err!r}"
        assert len(lines) == 1 and lines[0].startswith("mcplan: error: "), f"{label}: {err!r}"
        assert "Traceback" not in err and out == "", label
        assert expected[name] in lines[0], f"{label}: {lines[0]}"


@pytest.mark.slow  # cli_runs: every case through the CLI, four as real processes
def test_cli_bad_inputs_name_the_file(cli_runs):
    results, _, _, _ = cli_runs
    for label, (_, _, err) in results.items():
        name = label.split(" ")[0]
        if name.startswith("demo"):
            assert DEMO_EXPECT[name][0] in err, f"{name}: {err}"
        else:
            assert ("rec.mvnx:" if name.startswith("mvnx") else "take.csv:") in err, f"{name}: {err}"


@pytest.mark.slow  # cli_runs: every case through the CLI, four as real processes
def test_cli_bad_inputs_leave_earlier_artifacts_byte_identical(cli_runs):
    _, before, after, folders = cli_runs
    assert before["files"] and before["demo"]
    assert after == before
    leftovers = [p for folder in folders.values() for p in folder.rglob(".*") if p.suffix != ".lock"]  # lock stays
    assert leftovers == []
    assert sorted(before["files"]) == ["rec/ingest.mcap", "rec/xsens_joints.parquet", "rec/xsens_segments.parquet",
                                       "take/ingest.mcap", "take/markers.parquet"]
