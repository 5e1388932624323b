"""C3D ingest: the real Vicon file, small files written here with exact values, corrupt inputs, and a demo
folder with a C3D instead of the Motive CSV (the same markers.parquet values)."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from mcplan.artifacts import parquet_metadata
from mcplan.errors import InputError
from stages.ingest.c3d import read_c3d
from stages.runner import run_stage
from helpers.c3d_files import (motive_csv_to_c3d, rename_parameter, set_header_word, set_parameter_bytes,
                               write_c3d)
from helpers.ingest_files import write_demo

ROOT = Path(__file__).resolve().parents[1]
PYTHON = ROOT / ".venv" / "bin" / "python"
VICON = ROOT.parent / "shared" / "realdata" / "c3d" / "biomechzoo_HC002D02_static.c3d"


def _mcplan(*argv) -> tuple[int, str, str]:
    from mcplan.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


# -- the real Vicon file -------------------------------------------------------------------

@pytest.fixture(scope="module")
def vicon():
    if not VICON.is_file():
        pytest.skip(f"{VICON} is absent")
    return read_c3d(VICON)


def _header_frames(path: Path) -> tuple[int, int]:
    first, last = struct.unpack_from("<HH", path.read_bytes(), 6)
    return first, last


def test_vicon_every_point_accounted_for(vicon):
    assert vicon.metadata["POINT:USED"] == "311"
    assert len(vicon.markers) + len(vicon.ignored_columns) == 311
    keys = [m.key for m in vicon.markers]
    assert len(set(keys)) == len(keys) == 200
    # labels 256.. come from POINT:LABELS2
    assert "JUG" in keys and "RWristMoment" not in keys and "Moment/RWristMoment" in vicon.ignored_columns
    assert "Angle/LHipAngles" in vicon.ignored_columns and "Scalar/LArchHeightIndex" in vicon.ignored_columns
    assert vicon.marker("JUG").type == "Modeled Marker" and vicon.marker("LASI").type == "Marker"
    assert vicon.marker("HEDO").id == "1" and vicon.metadata["MANUFACTURER:COMPANY"] == "Vicon"


def test_vicon_rate_and_frames(vicon):
    first, last = _header_frames(VICON)
    assert (first, last) == (50, 100)
    assert vicon.frame_rate == 100.0 and vicon.length_unit == "mm"
    assert vicon.n_frames == last - first + 1 == 51
    assert vicon.frame.tolist() == list(range(50, 101))
    # the capture's frame 1 is at 0 s, so the trial's first frame (50) is at 0.49 s
    assert np.allclose(vicon.time_s, (vicon.frame - 1) / 100.0) and vicon.time_s[0] == pytest.approx(0.49)
    assert vicon.default_up_axis == "z"


def test_vicon_positions_in_metres(vicon):
    xyz = np.stack([m.xyz for m in vicon.markers], axis=1)  # (frames, markers, 3), Vicon's Z-up lab frame
    assert np.isfinite(xyz).all()
    assert -0.01 <= np.nanmin(xyz[..., 2]) and np.nanmax(xyz[..., 2]) < 2.0
    assert np.nanmax(np.abs(xyz[..., :2])) < 2.0
    head = vicon.marker("LFHD").xyz[:, 2]
    assert 1.3 < head.mean() < 2.0  # a standing adult's forehead
    assert np.ptp(vicon.marker("LASI").xyz, axis=0).max() < 0.01  # a static trial hardly moves


def test_vicon_through_the_cli(tmp_path, vicon):
    rc, out, err = _mcplan("ingest", VICON, "--out", tmp_path, "--no-mcap")
    assert rc == 0 and err == "", err
    table = pq.read_table(tmp_path / VICON.stem / "markers.parquet")
    frame = table.column("frame").to_numpy()
    assert table.num_rows == 51 and frame.tolist() == list(range(50, 101))
    assert np.allclose(table.column("optitrack_time_s").to_numpy(), (frame - 1) / 100.0)
    assert parquet_metadata(tmp_path / VICON.stem / "markers.parquet")["frame"] == "optitrack_zup_from_z"
    # Z-up kept as it is
    assert np.allclose(table.column("LASI_z").to_numpy(), vicon.marker("LASI").xyz[:, 2])


# -- small files written here ---------------------------------------------------------------

def _coordinates(n=6, k=3, step=0.5):
    """Values exactly representable in float32, so that the C3D round trip is exact."""
    return (np.arange(n * k * 3, dtype=float).reshape(n, k, 3) * step + 100.0)


@pytest.mark.parametrize("unit,scale", [("mm", 1e-3), ("cm", 1e-2), ("m", 1.0)])
def test_units_converted_to_metres(tmp_path, unit, scale):
    xyz = _coordinates()
    if unit == "m":
        xyz = xyz / 256.0  # still exact in float32, plausible in metres
    take = read_c3d(write_c3d(tmp_path / "u.c3d", ["A", "B", "C"], xyz, rate=120.0, unit=unit))
    assert take.length_unit == unit and take.frame_rate == 120.0
    for k, name in enumerate("ABC"):
        np.testing.assert_array_equal(take.marker(name).xyz, xyz[:, k] * scale)


def test_integer_c3d_scaled_to_metres(tmp_path):
    xyz = _coordinates(n=5, k=2, step=0.5)  # 16-bit integers in steps of 0.5 mm, exact in binary
    invalid = np.zeros((5, 2), bool)
    invalid[3, 0] = True
    take = read_c3d(write_c3d(tmp_path / "int.c3d", ["A", "B"], xyz, integer_scale=0.5, invalid=invalid))
    np.testing.assert_allclose(take.marker("B").xyz, xyz[:, 1] * 1e-3, atol=1e-12, rtol=0)
    assert take.marker("A").valid.tolist() == [True, True, True, False, True]


def test_invalid_residual_is_a_gap_and_no_frame_is_dropped(tmp_path):
    xyz = _coordinates(n=8)
    invalid = np.zeros((8, 3), bool)
    invalid[2:5, 1] = True                      # residual -1 (the coordinates left in the file are ignored)
    xyz[6, 2] = 0.0                              # a writer's other convention: exactly (0, 0, 0)
    take = read_c3d(write_c3d(tmp_path / "gaps.c3d", ["A", "B", "C"], xyz, invalid=invalid, first_frame=50))
    assert take.n_frames == 8 and take.frame.tolist() == list(range(50, 58))
    np.testing.assert_allclose(take.time_s, np.arange(49, 57) / 100.0, atol=1e-12)
    b = take.marker("B")
    assert np.isnan(b.xyz[2:5]).all() and b.valid.tolist() == [True, True, False, False, False, True, True, True]
    np.testing.assert_array_equal(b.xyz[b.valid], xyz[b.valid, 1] * 1e-3)
    assert take.marker("C").valid.tolist() == [True] * 6 + [False, True]
    assert take.marker("A").valid.all()


def test_labels_two_lists_empty_and_duplicate(tmp_path):
    xyz = _coordinates(n=3, k=6)
    take = read_c3d(write_c3d(tmp_path / "labels.c3d", ["Hip", "", "Knee"], xyz, more_labels=["Hip", "LKneeAngles"],
                              extra_labels={"ANGLES": ["LKneeAngles"]}))
    # six points, five labels: the sixth has none; LKneeAngles is a model output, not a position
    assert [m.key for m in take.markers] == ["Hip [1]", "Unlabeled 2", "Knee", "Hip [4]", "Unlabeled 6"]
    assert [m.name for m in take.markers] == ["Hip", "Unlabeled 2", "Knee", "Hip", "Unlabeled 6"]
    assert [m.id for m in take.markers] == ["1", "2", "3", "4", "6"]
    assert take.ignored_columns == ["Angle/LKneeAngles"]
    np.testing.assert_array_equal(take.marker("Hip [4]").xyz, xyz[:, 3] * 1e-3)


def test_label_keys_stay_unique_when_a_label_looks_renamed(tmp_path):
    labels = ["A", "A [1]", "A", "Unlabeled 5", ""]
    take = read_c3d(write_c3d(tmp_path / "labels.c3d", labels, _coordinates(n=2, k=5)))
    keys = [m.key for m in take.markers]
    assert keys == ["A [1] [1]", "A [1] [2]", "A [3]", "Unlabeled 5 [4]", "Unlabeled 5 [5]"]
    assert len(set(keys)) == len(keys)


@pytest.mark.parametrize("up_axis,expected", [(None, lambda p: p), ("z", lambda p: p),
                                              ("y", lambda p: np.column_stack([p[:, 0], -p[:, 2], p[:, 1]]))])
def test_up_axis_default_z_and_overridden(tmp_path, up_axis, expected):
    xyz = _coordinates(n=4, k=1)
    path = write_c3d(tmp_path / "take.c3d", ["A"], xyz, unit="mm")
    rc, _, err = _mcplan("ingest", path, "--out", tmp_path / "out", "--no-mcap",
                         *(["--up-axis", up_axis] if up_axis else []))
    assert rc == 0, err
    table = pq.read_table(tmp_path / "out" / "take" / "markers.parquet")
    got = np.column_stack([table.column(f"A_{a}").to_numpy() for a in "xyz"])
    np.testing.assert_allclose(got, expected(xyz[:, 0] * 1e-3), atol=1e-12)
    if up_axis == "y":  # a Y-up recording turned Z-up: its Y becomes the height
        np.testing.assert_allclose(got[:, 2], xyz[:, 0, 1] * 1e-3)


# -- corrupt inputs --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def good_c3d(tmp_path_factory) -> bytes:
    path = write_c3d(tmp_path_factory.mktemp("good") / "good.c3d", ["A", "B"], _coordinates(n=20, k=2))
    return path.read_bytes()


def bad_cases(good: bytes) -> dict:
    """name -> (file bytes, message fragment)."""
    zero_frames = set_header_word(good, 5, 0)
    zero_frames = set_parameter_bytes(zero_frames, "TRIAL", "ACTUAL_END_FIELD", struct.pack("<HH", 0, 0))
    zero_frames = set_parameter_bytes(zero_frames, "POINT", "FRAMES", struct.pack("<H", 0))
    nan = struct.pack("<f", float("nan"))
    return {
        "zero_bytes": (b"", "not a C3D file"),
        "text_renamed": (b"Frame,Time\n" + b"0,0.0,1.0,2.0,3.0\n" * 60, "not a C3D file: byte 2"),
        "short_text": (b"hello, this is not motion capture\n", "shorter than the 512-byte header"),
        "truncated_data": (good[: len(good) - 512 + 100], "truncated file"),
        "truncated_parameters": (good[:600], "ends inside its parameter section"),
        "parameter_pointer_beyond_file": (bytes([90]) + good[1:], "lies beyond the end of the file"),
        "parameter_pointer_zero": (bytes([0]) + good[1:], "block 1 is the header"),
        "parameter_pointer_wrong_block": (bytes([3]) + good[1:], "processor type"),
        "zero_frames": (zero_frames, "no frames"),
        "no_labels": (rename_parameter(good, "POINT", "LABELS", "LABELX"), "no labelled markers"),
        "no_rate": (rename_parameter(good, "POINT", "RATE", "RATX"), "no POINT:RATE"),
        "nan_rate": (set_parameter_bytes(good, "POINT", "RATE", nan), "nan POINT:RATE"),
        "unknown_unit": (set_parameter_bytes(good, "POINT", "UNITS", b"in"), "POINT:UNITS 'in'"),
        "no_units": (rename_parameter(good, "POINT", "UNITS", "UNITX"), "no POINT:UNITS"),
    }


@pytest.fixture(scope="module")
def cases(good_c3d):
    return bad_cases(good_c3d)


def test_many_distinct_corrupt_inputs(cases):
    assert sorted(cases) == sorted(CASE_NAMES) and len(cases) >= 6


CASE_NAMES = ["zero_bytes", "text_renamed", "short_text", "truncated_data", "truncated_parameters",
              "parameter_pointer_beyond_file", "parameter_pointer_zero", "parameter_pointer_wrong_block",
              "zero_frames", "no_labels", "no_rate", "nan_rate", "unknown_unit", "no_units"]


@pytest.mark.parametrize("name", CASE_NAMES)
def test_corrupt_c3d_raises_input_error_naming_the_file(tmp_path, cases, name):
    content, fragment = cases[name]
    path = tmp_path / "take.c3d"
    path.write_bytes(content)
    with pytest.raises(InputError) as err:
        read_c3d(path)
    message = str(err.value)
    assert message.startswith(f"{path}") and fragment in message, message


def test_truncated_data_names_the_frame(tmp_path, good_c3d):
    # 20 frames of 2 points x 16 bytes from block 4: cut after 7 whole frames
    data_start = (struct.unpack_from("<H", good_c3d, 16)[0] - 1) * 512
    path = tmp_path / "cut.c3d"
    path.write_bytes(good_c3d[: data_start + 7 * 32 + 5])
    with pytest.raises(InputError) as err:
        read_c3d(path)
    assert err.value.frame == 8 and "after 7 of 20 frames" in str(err.value)


def test_corrupt_c3d_through_the_cli_exit_2_one_line_nothing_written(tmp_path, cases):
    out = tmp_path / "out"
    for name, (content, fragment) in cases.items():
        path = tmp_path / name / "take.c3d"
        path.parent.mkdir()
        path.write_bytes(content)
        rc, stdout, err = _mcplan("ingest", path, "--out", out)
        lines = err.strip().splitlines()
        assert rc == 2, f"{name}: exit {rc}: {err}"
        assert len(lines) == 1 and lines[0].startswith(f"mcplan: error: {path}"), f"{name}: {err!r}"
        assert fragment in lines[0] and "Traceback" not in err and stdout == "", f"{name}: {err!r}"
    assert not out.exists() or not any(out.rglob("*"))


@pytest.mark.parametrize("name", ["truncated_parameters", "zero_frames"])
def test_corrupt_c3d_as_a_real_process(tmp_path, cases, name):
    path = tmp_path / "take.c3d"
    path.write_bytes(cases[name][0])
    proc = subprocess.run([str(PYTHON), "-m", "mcplan.cli", "ingest", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                          timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr and str(path) in proc.stderr
    assert not (tmp_path / "out").exists()


# -- a demo folder with a C3D ----------------------------------------------------------------

@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    base = tmp_path_factory.mktemp("c3d_demo")
    csv_demo = base / "csv"
    write_demo(csv_demo, duration_s=3.0, with_xsens=False)
    c3d_demo = base / "c3d"
    c3d_demo.mkdir()
    shutil.copy(csv_demo / "scene.yaml", c3d_demo / "scene.yaml")
    motive_csv_to_c3d(csv_demo / "optitrack.csv", c3d_demo / "optitrack.c3d")
    return base, csv_demo, c3d_demo


def test_demo_with_c3d_gives_the_csv_markers(demos):
    base, csv_demo, c3d_demo = demos
    from_csv = run_stage("ingest", csv_demo, out_root=base / "out_csv")
    from_c3d = run_stage("ingest", c3d_demo, out_root=base / "out_c3d")
    assert from_c3d.manifest["status"] == "ok" and "raw/optitrack.c3d" in from_c3d.manifest["inputs"]
    a = pq.read_table(from_csv.stage_dir / "markers.parquet").to_pandas()
    b = pq.read_table(from_c3d.stage_dir / "markers.parquet").to_pandas()
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    positions = [c for c in a.columns if c[-2:] in ("_x", "_y", "_z")]
    np.testing.assert_allclose(b[positions].to_numpy(), a[positions].to_numpy(), atol=1e-6, rtol=0)
    flags = [c for c in a.columns if c.endswith(("_valid", "_filled"))]
    assert (a[flags] == b[flags]).all().all() and (~a["LHand_valid"]).sum() > 0
    # C3D counts frames from 1, Motive from 0: other frame numbers, the same times
    assert (b["frame"] == a["frame"] + 1).all()
    np.testing.assert_allclose(b["optitrack_time_s"], a["optitrack_time_s"], atol=1e-12, rtol=0)
    np.testing.assert_allclose(b["time_s"], a["time_s"], atol=1e-12, rtol=0)
    summary = from_c3d.manifest["summary"]["optitrack"]
    assert summary["file"] == "optitrack.c3d" and summary["format_version"] == "C3D"
    assert summary["obstacle_frame"]["up_axis"] == "y"  # scene.yaml's setting, obeyed for C3D too


def test_demo_with_xsens_and_c3d_finds_the_same_clock_offset(tmp_path):
    csv_demo, c3d_demo = tmp_path / "csv", tmp_path / "c3d"
    truth = write_demo(csv_demo, duration_s=3.0)
    shutil.copytree(csv_demo, c3d_demo)
    motive_csv_to_c3d(c3d_demo / "optitrack.csv", c3d_demo / "optitrack.c3d")
    (c3d_demo / "optitrack.csv").unlink()
    from_csv = run_stage("ingest", csv_demo, out_root=tmp_path / "out_csv").manifest["summary"]
    from_c3d = run_stage("ingest", c3d_demo, out_root=tmp_path / "out_c3d").manifest["summary"]
    assert from_c3d["clock_offset_s"] == pytest.approx(truth.clock_offset_s, abs=0.002)
    assert from_c3d["clock_offset_s"] == pytest.approx(from_csv["clock_offset_s"], abs=1e-6)
    assert from_c3d["xsens_to_obstacle"]["yaw_deg"] == pytest.approx(from_csv["xsens_to_obstacle"]["yaw_deg"],
                                                                     abs=1e-4)


def test_demo_c3d_default_up_axis_is_z(demos, tmp_path):
    base, csv_demo, _ = demos
    folder = tmp_path / "zup"
    folder.mkdir()
    scene = yaml.safe_load((csv_demo / "scene.yaml").read_text())
    del scene["human"]["optitrack"]  # no up axis in scene.yaml: a C3D is taken as Z-up
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene))
    motive_csv_to_c3d(csv_demo / "optitrack.csv", folder / "markers.c3d", up_axis="z")
    rc, _, err = _mcplan("stage", "ingest", folder, "--out", tmp_path / "out")
    assert rc == 0, err
    a = pq.read_table(run_stage("ingest", csv_demo, out_root=base / "out_csv").stage_dir / "markers.parquet")
    b = pq.read_table(tmp_path / "out" / "ingest" / "markers.parquet")
    for column in ("LHand_x", "LHand_y", "LHand_z", "TableB_z"):
        np.testing.assert_allclose(b.column(column).to_numpy(), a.column(column).to_numpy(), atol=1e-6, rtol=0)


def test_demo_with_csv_and_c3d_is_an_error_naming_both(demos, tmp_path):
    _, csv_demo, c3d_demo = demos
    folder = tmp_path / "both"
    shutil.copytree(csv_demo, folder)
    shutil.copy(c3d_demo / "optitrack.c3d", folder / "optitrack.c3d")
    rc, out, err = _mcplan("stage", "ingest", folder, "--out", tmp_path / "out")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "optitrack.csv" in err and "optitrack.c3d" in err and str(folder) in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.parquet"))


def test_inspect_a_c3d_file(vicon):
    rc, out, err = _mcplan("inspect", VICON)
    assert rc == 0, err
    assert "(C3D, mm, Vicon, Vicon Nexus)" in out and "numbered 50..100" in out and "points: 311" in out
    assert "markers (200):" in out and "LASI" in out
