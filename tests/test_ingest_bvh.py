"""BVH ingest: the real files in ../shared/realdata/bvh, forward kinematics on small files with a known
answer, axes and units, bad inputs (reader and CLI), and a demo folder with a BVH run through the stage."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from scipy.spatial.transform import Rotation

from mcplan.artifacts import parquet_metadata
from mcplan.config import load_config
from mcplan.errors import InputError
from stages.ingest.bvh import XSENS_SEGMENTS, frame_rate_from, read_bvh, skeleton_styles
from stages.runner import run_stage
from helpers.bvh_files import ROT_ZYX, cmu_skeleton, motionbuilder_skeleton, write_bvh, z_up
from helpers.ingest_files import write_mvnx

ROOT = Path(__file__).resolve().parents[1]
REALDATA = ROOT.parent / "shared" / "realdata"
BVH_DIR = REALDATA / "bvh"
SFU = BVH_DIR / "sfu_0007_Crawling001.bvh"
XSENS_BVH = BVH_DIR / "blender-mvnx-io_test_mocap_xsens.bvh"
XSENS_MVNX = REALDATA / "mvnx" / "blender-mvnx-io_test_mocap.mvnx"
INCH = 0.0254
# file axes of a Y-up BVH facing +Z (left +X) -> x forward, y left, z up
A_YUP = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])


def realdata(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"{path} is not available")
    return path


def seg(rec, name):
    k = rec.segments.index(name)
    return rec.segment_stream("position")[:, k], rec.segment_stream("orientation")[:, k]


def as_matrix(quat_wxyz):
    return Rotation.from_quat(np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]).as_matrix()


# -- real files ---------------------------------------------------------------------

def _declared_frames(path: Path) -> tuple[int, float, int]:
    """Frames, Frame Time and the number of motion rows, read from the file independently of the reader."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == "MOTION")
    frames = int(lines[start + 1].split(":")[1])
    frame_time = float(lines[start + 2].split(":")[1])
    rows = sum(1 for line in lines[start + 3:] if line.strip())
    return frames, frame_time, rows


def test_sfu_crawl_frames_rate_and_style():
    path = realdata(SFU)
    frames, frame_time, rows = _declared_frames(path)
    assert (frames, rows, frame_time) == (1575, 1575, 0.008333)
    rec = read_bvh(path)
    assert rec.n_frames == 1575 and rec.frame_rate == 120.0
    assert rec.skeleton_style == "sfu" and rec.length_unit == "inch"
    assert rec.segments == list(XSENS_SEGMENTS)
    assert rec.time_s[-1] == pytest.approx(1574 / 120.0)
    assert 1.5 < rec.standing_height_m < 1.8
    np.testing.assert_array_equal(rec.zup_rotation, A_YUP)
    assert max(rec.rest_pose_deviation_deg.values()) < 1.0   # its rest pose is a T-pose


def test_sfu_crawl_hands_and_knees_rest_on_the_floor():
    rec = read_bvh(realdata(SFU))
    for name in ("LeftHand", "RightHand", "LeftLowerLeg", "RightLowerLeg"):
        z = seg(rec, name)[0][:, 2]
        # the wrist and knee joint centres sit a few cm above the floor for much of the take
        assert np.percentile(z, 10) < 0.1, name
        assert z.min() > -0.02, name
    pelvis_z = seg(rec, "Pelvis")[0][:, 2]
    assert 0.2 < np.median(pelvis_z) < 0.6  # crawling: hips at knee-on-floor height, not standing
    head_z = seg(rec, "Head")[0][:, 2]
    assert np.median(head_z) < 0.8


def test_xsens_bvh_frames_rate_and_standing_reference_pose():
    path = realdata(XSENS_BVH)
    frames, _, rows = _declared_frames(path)
    rec = read_bvh(path)
    assert rec.n_frames == frames == rows == 112 and rec.frame_rate == 60.0
    assert rec.skeleton_style == "xsens_mvn" and rec.length_unit == "cm"
    # frame 0 is a standing reference pose: toes on the floor, pelvis at hip height, head above the shoulders
    z = {name: seg(rec, name)[0][0, 2] for name in XSENS_SEGMENTS}
    assert abs(z["LeftToe"]) < 0.02 and abs(z["RightToe"]) < 0.02
    assert 0.8 < z["Pelvis"] < 1.0
    assert z["Head"] > z["T8"] > z["Pelvis"] > z["LeftLowerLeg"] > z["LeftFoot"]
    assert 1.35 < z["Head"] < 1.6
    left, right = seg(rec, "LeftHand")[0][0], seg(rec, "RightHand")[0][0]
    assert left[1] > 0.5 and right[1] < -0.5  # T-pose: left hand on +y (left), right on -y


def test_xsens_bvh_orientations_match_the_mvnx_of_the_same_take():
    """Xsens exported this take as MVNX and BVH: after frame 0 the segment frames agree within a degree."""
    rec = read_bvh(realdata(XSENS_BVH))
    from stages.ingest.mvnx import read_mvnx
    mvnx = read_mvnx(realdata(XSENS_MVNX))
    q_bvh, q_mvnx = rec.segment_stream("orientation")[1:], mvnx.segment_stream("orientation")[1:]
    relative = np.einsum("nkji,nkjl->nkil", as_matrix(q_mvnx), as_matrix(q_bvh))
    angle = np.degrees(Rotation.from_matrix(relative.reshape(-1, 3, 3)).magnitude())
    assert np.median(angle) < 0.3 and angle.max() < 2.0


# -- forward kinematics with a known answer ---------------------------------------------

def _expected_zup(p_file_inch):
    return A_YUP @ np.asarray(p_file_inch, dtype=float) * INCH


def test_cmu_inches_zyx_root_rotation_moves_the_hand_where_expected(tmp_path):
    """Root at (10, 36, -5) in, turned 90° about Y: the left hand's chain (27, 16, 0) ends at (0, 16, -27)."""
    skeleton = cmu_skeleton(ROT_ZYX)
    motion = {"Hips": np.array([[10.0, 36.0, -5.0, 0.0, 90.0, 0.0]])}   # Xp Yp Zp Zr Yr Xr
    rec = read_bvh(write_bvh(tmp_path / "cmu.bvh", skeleton, motion, n_frames=1))
    assert rec.skeleton_style == "cmu" and rec.length_unit == "inch"
    hand, _ = seg(rec, "LeftHand")
    np.testing.assert_allclose(hand[0], _expected_zup([10 + 0, 36 + 16, -5 - 27]), atol=1e-9)
    pelvis, pelvis_q = seg(rec, "Pelvis")
    np.testing.assert_allclose(pelvis[0], _expected_zup([10, 36, -5]), atol=1e-9)
    # turning about the file's up axis (Y) is a yaw about z in the project's frame
    np.testing.assert_allclose(as_matrix(pelvis_q[0]), Rotation.from_euler("z", 90, degrees=True).as_matrix(),
                               atol=1e-9)


def test_cmu_zyx_channel_order_is_intrinsic_in_the_listed_order(tmp_path):
    skeleton = cmu_skeleton(ROT_ZYX)
    angles = np.array([30.0, 40.0, 50.0])                                  # about Z, then Y, then X
    motion = {"LeftArm": angles[None], "Hips": np.array([[0.0, 40.0, 0.0, 0.0, 0.0, 0.0]])}
    rec = read_bvh(write_bvh(tmp_path / "cmu.bvh", skeleton, motion, n_frames=1))
    R = Rotation.from_euler("ZYX", angles, degrees=True).as_matrix()      # intrinsic Rz·Ry·Rx
    arm = np.array([0, 40 + 2 + 8 + 6, 0]) + np.array([1.5 + 5, 0, 0])    # Hips -> ... -> LeftArm, in
    fore = arm + R @ np.array([11.0, 0, 0])
    hand = fore + R @ np.array([9.5, 0, 0])
    np.testing.assert_allclose(seg(rec, "LeftUpperArm")[0][0], _expected_zup(arm), atol=1e-9)
    np.testing.assert_allclose(seg(rec, "LeftForeArm")[0][0], _expected_zup(fore), atol=1e-9)
    np.testing.assert_allclose(seg(rec, "LeftHand")[0][0], _expected_zup(hand), atol=1e-9)
    np.testing.assert_allclose(as_matrix(seg(rec, "LeftUpperArm")[1][0]), A_YUP @ R @ A_YUP.T, atol=1e-9)
    np.testing.assert_allclose(as_matrix(seg(rec, "LeftHand")[1][0]), A_YUP @ R @ A_YUP.T, atol=1e-9)
    # T12 is halfway along the Spine bone and rides on it
    np.testing.assert_allclose(seg(rec, "T12")[0][0], _expected_zup([0, 40 + 2 + 4, 0]), atol=1e-9)


def test_motionbuilder_xyz_order_and_position_channels_on_a_non_root_joint(tmp_path):
    """Namespace 'Character1_', centimetres, XYZ order; the left forearm's position channels replace its OFFSET."""
    skeleton = motionbuilder_skeleton()
    angles = np.array([20.0, -35.0, 60.0])
    fore_translation = np.array([30.0, 1.0, -2.0])                       # cm, instead of OFFSET (27.94, 0, 0)
    motion = {"Character1_LeftArm": angles[None],
              "Character1_LeftForeArm": np.concatenate([fore_translation, [0.0, 0.0, 0.0]])[None],
              "Character1_Hips": np.array([[5.0, 100.0, 7.0, 0.0, 0.0, 0.0]])}
    rec = read_bvh(write_bvh(tmp_path / "mobu.bvh", skeleton, motion, n_frames=1))
    assert rec.skeleton_style == "motionbuilder" and rec.joint_prefix == "Character1_"
    assert rec.length_unit == "cm"
    R = Rotation.from_euler("XYZ", angles, degrees=True).as_matrix()      # intrinsic Rx·Ry·Rz
    s = 2.54
    arm = np.array([5.0, 100.0, 7.0]) + np.array([0, (2 + 5 + 5 + 6) * s, 0]) + np.array([(1.5 + 5) * s, 0, 0])
    fore = arm + R @ fore_translation
    hand = fore + R @ np.array([9.5 * s, 0, 0])
    cm_to_zup = lambda p: A_YUP @ p * 0.01  # noqa: E731
    np.testing.assert_allclose(seg(rec, "LeftForeArm")[0][0], cm_to_zup(fore), atol=1e-9)
    np.testing.assert_allclose(seg(rec, "LeftHand")[0][0], cm_to_zup(hand), atol=1e-9)
    np.testing.assert_allclose(as_matrix(seg(rec, "LeftForeArm")[1][0]), A_YUP @ R @ A_YUP.T, atol=1e-9)


def test_a_mixamo_namespace_is_recognised(tmp_path):
    rec = read_bvh(write_bvh(tmp_path / "mixamo.bvh", motionbuilder_skeleton(prefix="mixamorig:"), n_frames=2))
    assert rec.skeleton_style == "motionbuilder" and rec.joint_prefix == "mixamorig:"
    assert rec.segment_joints["LeftUpperArm"] == "LeftArm"


def _some_motion(skeleton_names, n, seed=5):
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    motion = {"Hips": np.column_stack([10 * np.sin(0.1 * t), 36 + np.cos(0.2 * t), 3 * t / n,
                                       rng.uniform(-40, 40, (1, 3)) * np.sin(0.05 * t + rng.uniform(0, 6, 3))])}
    for name in skeleton_names:
        motion[name] = rng.uniform(-60, 60, (1, 3)) * np.sin(0.07 * t + rng.uniform(0, 6, 3))
    return motion


def test_y_up_and_z_up_files_give_the_same_segments(tmp_path):
    skeleton = cmu_skeleton(ROT_ZYX)
    motion = _some_motion(["LeftArm", "LeftForeArm", "RightUpLeg", "RightLeg", "Spine", "Neck"], 20)
    y_rec = read_bvh(write_bvh(tmp_path / "y.bvh", skeleton, motion, n_frames=20))
    z_skeleton, z_motion = z_up(skeleton, motion)
    z_path = write_bvh(tmp_path / "z.bvh", z_skeleton, z_motion, n_frames=20)
    for up_axis in ("auto", "z"):
        z_rec = read_bvh(z_path, up_axis=up_axis)
        np.testing.assert_allclose(z_rec.streams["position"], y_rec.streams["position"], atol=1e-9)
        np.testing.assert_allclose(z_rec.streams["orientation"], y_rec.streams["orientation"], atol=1e-9)
    assert z_rec.zup_rotation.tolist() == [[0, -1, 0], [1, 0, 0], [0, 0, 1]]   # forward is -Y in that file


def test_rest_pose_is_the_identity_pose(tmp_path):
    rec = read_bvh(write_bvh(tmp_path / "rest.bvh", cmu_skeleton(), n_frames=2))
    quat = rec.segment_stream("orientation")
    np.testing.assert_allclose(quat[..., 0], 1.0, atol=1e-12)
    left, right = seg(rec, "LeftHand")[0][0], seg(rec, "RightHand")[0][0]
    assert left[1] > 0 > right[1] and abs(left[0]) < 1e-12   # arms out to the sides, along y


def _rotated_below(node, joint, R, inside=False):
    """The skeleton with every OFFSET below ``joint`` turned by R (the joint's own bone and beyond)."""
    name, offset, channels, children = node
    if inside:
        offset = tuple(R @ np.asarray(offset, dtype=float))
    return (name, offset, channels, [_rotated_below(c, joint, R, inside or name == joint) for c in children])


def test_a_rest_pose_that_is_not_a_t_pose_is_reported(tmp_path):
    down = Rotation.from_euler("z", -45, degrees=True).as_matrix()    # file axes: left arm (+X) turned down
    skeleton = _rotated_below(cmu_skeleton(), "LeftArm", down)
    rec = read_bvh(write_bvh(tmp_path / "apose.bvh", skeleton, n_frames=2))
    deviation = rec.rest_pose_deviation_deg
    assert deviation["LeftUpperArm-LeftForeArm"] == pytest.approx(45.0, abs=0.01)
    assert deviation["RightUpperArm-RightForeArm"] == pytest.approx(0.0, abs=0.01)


def test_length_unit_override_and_frame_rates(tmp_path):
    path = write_bvh(tmp_path / "cmu.bvh", cmu_skeleton(), n_frames=2, frame_time="0.016667")
    auto, metres = read_bvh(path), read_bvh(path, length_unit="cm")
    np.testing.assert_allclose(metres.streams["position"], auto.streams["position"] * 0.01 / INCH, atol=1e-12)
    assert auto.frame_rate == 60.0
    assert frame_rate_from(0.008333) == 120.0 and frame_rate_from(0.0041667) == 240.0
    assert frame_rate_from(0.04) == 25.0 and frame_rate_from(0.03) == pytest.approx(33.3333, abs=1e-4)


def test_every_style_maps_all_23_segments():
    styles = skeleton_styles()
    assert {"xsens_mvn", "cmu", "sfu", "motionbuilder"} <= set(styles)
    for sources in styles.values():
        assert list(sources) == list(XSENS_SEGMENTS)


# -- bad inputs -----------------------------------------------------------------------

def _good_text(tmp_path) -> str:
    return write_bvh(tmp_path / "good.bvh", cmu_skeleton(), n_frames=4).read_text()


def _line_of(text: str, needle: str, nth: int = 0) -> int:
    at = -1
    for _ in range(nth + 1):
        at = text.index(needle, at + 1)
    return text[:at].count("\n") + 1


def _rows_start(text: str) -> int:
    return _line_of(text, "Frame Time:") + 1


def _replace_line(text: str, line: int, new: str) -> str:
    lines = text.split("\n")
    lines[line - 1] = new
    return "\n".join(lines)


def bad_cases(good: str) -> dict:
    """name -> (file text, message fragment, location regex after the file name)."""
    rows = _rows_start(good)
    row2 = good.split("\n")[rows + 1]
    values = row2.split()
    channels_line = _line_of(good, "CHANNELS 3", 2)
    motion_line = _line_of(good, "MOTION")
    offset_line = _line_of(good, "OFFSET", 3)
    last_brace = good[: good.index("MOTION")].rstrip().rfind("}")
    return {
        "empty": ("", "empty file", r":1\b"),
        "not_bvh": ("hello, this is not motion capture\n", "expected HIERARCHY", r":1\b"),
        "unknown_channel": (good.replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation", 1), "unknown channel "
                            "'Wrotation'", rf":{_line_of(good, 'CHANNELS 3 Zrotation')}\b"),
        "channel_count": (_replace_line(good, channels_line, "\t\tCHANNELS 3 Zrotation Yrotation"),
                          "declares 3 channels but lists 2", rf":{channels_line}\b"),
        "missing_brace": (good[:last_brace] + good[last_brace + 1:], "unbalanced braces", rf":{motion_line}\b"),
        "extra_brace": (good.replace("MOTION", "}\nMOTION", 1), "after the root joint's closing brace",
                        rf":{motion_line}\b"),
        "offset_non_numeric": (_replace_line(good, offset_line, "\tOFFSET 0.0 abc 0.0"), "non-numeric OFFSET",
                               rf":{offset_line}\b"),
        "missing_frames_line": (good.replace("Frames: 4\n", "", 1), "expected 'Frames:'",
                                rf":{_line_of(good, 'Frames:')}\b"),
        "frames_too_many_declared": (good.replace("Frames: 4", "Frames: 6", 1), "the file ends after 4 motion rows",
                                     r":\d+, frame 4\b"),
        "frames_too_few_declared": (good.replace("Frames: 4", "Frames: 3", 1), "more motion rows",
                                    rf":{rows + 3}, frame 3\b"),
        "row_value_count": (_replace_line(good, rows + 1, " ".join(values[:-1])), "wrong number of values",
                            rf":{rows + 1}, frame 1\b"),
        "row_non_numeric": (_replace_line(good, rows + 1, " ".join(values[:5] + ["x1"] + values[6:])),
                            "non-numeric value 'x1' (value 6)", rf":{rows + 1}, frame 1\b"),
        "row_nan": (_replace_line(good, rows + 2, " ".join(["nan"] + values[1:])), "non-finite value",
                    rf":{rows + 2}, frame 2\b"),
        "zero_frame_time": (good.replace("Frame Time: 0.008333", "Frame Time: 0", 1), "must be positive",
                            rf":{_line_of(good, 'Frame Time:')}\b"),
        "no_motion": (good[: good.index("MOTION")], "the file ends", r":\d+\b"),
        "unknown_skeleton": (good.replace("LeftUpLeg", "LThigh").replace("RightUpLeg", "RThigh"),
                             "unknown BVH skeleton", r": .*lacks (?=.*LeftUpLeg)(?=.*RightUpLeg)"),
    }


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad_bvh")
    good = _good_text(folder)
    paths = {}
    for name, (text, fragment, where) in bad_cases(good).items():
        path = folder / f"{name}.bvh"
        path.write_text(text)
        paths[name] = (path, fragment, where)
    return paths


def _case_names():
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        return list(bad_cases(_good_text(Path(tmp))))


@pytest.mark.parametrize("name", _case_names())
def test_bad_bvh_raises_input_error_naming_file_and_place(cases, name):
    path, fragment, where = cases[name]
    with pytest.raises(InputError) as info:
        read_bvh(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert fragment in message, message
    assert re.search(re.escape(str(path)) + where, message), message


def test_binary_file_is_an_input_error(tmp_path):
    path = tmp_path / "junk.bvh"
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match=re.escape(str(path)) + r":\d+"):
        read_bvh(path)


@pytest.mark.parametrize("name", ["empty", "unknown_channel", "missing_brace", "frames_too_many_declared",
                                  "row_non_numeric", "zero_frame_time", "unknown_skeleton"])
def test_cli_bad_bvh_is_one_line_exit_2_nothing_written(cases, tmp_path, name):
    path, fragment, _ = cases[name]
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "mcplan.cli", "ingest", str(path), "--out", str(out)],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().count("\n") == 0 and str(path) in result.stderr and fragment in result.stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("name", _case_names())
def test_every_bad_bvh_through_main_is_exit_2_one_line_nothing_written(cases, tmp_path, name):
    import contextlib
    import io
    from mcplan.cli import main
    path, fragment, where = cases[name]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["ingest", str(path), "--out", str(tmp_path / "out")])
    assert rc == 2 and out.getvalue() == ""
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and re.search(re.escape(str(path)) + where, lines[0])
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_cli_converts_a_bvh_file(tmp_path):
    path = write_bvh(tmp_path / "walk.bvh", cmu_skeleton(), _some_motion(["LeftUpLeg", "RightLeg"], 30), n_frames=30)
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "mcplan.cli", "ingest", str(path), "--out", str(out)],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert "30 frames at 120 Hz" in result.stdout and "cmu skeleton" in result.stdout
    table = pq.read_table(out / "walk" / "xsens_segments.parquet")
    assert table.num_rows == 30
    for name in XSENS_SEGMENTS:
        assert f"{name}_qw" in table.column_names and f"{name}_z" in table.column_names
    meta = parquet_metadata(out / "walk" / "xsens_segments.parquet")
    assert meta["frame"] == "xsens_world" and meta["bvh"]["skeleton_style"] == "cmu"
    assert (out / "walk" / "xsens_joints.parquet").is_file() and (out / "walk" / "ingest.mcap").is_file()


def test_cli_knows_a_bvh_file_by_its_content(tmp_path):
    path = write_bvh(tmp_path / "take.txt", cmu_skeleton(), n_frames=4)
    out = tmp_path / "out"
    from mcplan.cli import main
    assert main(["ingest", str(path), "--out", str(out), "--no-mcap"]) == 0
    assert pq.read_table(out / "take" / "xsens_segments.parquet").num_rows == 4


# -- the stage on a demo folder --------------------------------------------------------

def _scene(folder: Path, yaw_deg=0.0, translation=(-0.9, 0.0, 0.0)) -> None:
    scene = {"human": {"body_height": 1.73,
                       "obstacle": {"size": [0.8, 3.8, 0.65], "markers": ["TableCorner", "TableA", "TableB"],
                                    "corner_marker_position": [0.0, 1.9, 0.65]},
                       "xsens_to_obstacle": {"translation": list(translation), "yaw_deg": yaw_deg}},
             "robot": {"obstacle": {"size": [0.8, 1.2, 0.25]}, "start_distance": 0.22}}
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene, sort_keys=False))


def test_stage_ingest_on_a_demo_folder_with_a_bvh(tmp_path):
    demo = tmp_path / "demo"
    demo.mkdir()
    n = 48
    bvh = write_bvh(demo / "demo.bvh", cmu_skeleton(), _some_motion(["LeftArm", "RightLeg"], n), n_frames=n)
    _scene(demo, yaw_deg=90.0)
    outcome = run_stage("ingest", demo, out_root=tmp_path / "out")
    assert outcome.status == "ran" and outcome.manifest["status"] == "ok"
    summary = outcome.manifest["summary"]["xsens"]
    assert summary["frames"] == n and summary["frame_rate_hz"] == 120.0 and summary["format"] == "bvh"
    assert summary["skeleton_style"] == "cmu"
    segments = pq.read_table(outcome.stage_dir / "xsens_segments.parquet")
    assert segments.num_rows == n
    assert parquet_metadata(outcome.stage_dir / "xsens_segments.parquet")["frame"] == "obstacle"
    # scene.yaml's pose is applied: a 90° yaw then the translation
    rec = read_bvh(bvh)
    pelvis = seg(rec, "Pelvis")[0]
    expected = pelvis @ Rotation.from_euler("z", 90, degrees=True).as_matrix().T + np.array([-0.9, 0.0, 0.0])
    got = np.column_stack([segments.column(f"Pelvis_{a}").to_numpy() for a in "xyz"])
    np.testing.assert_allclose(got, expected, atol=1e-9)
    joints = pq.read_table(outcome.stage_dir / "xsens_joints.parquet")
    assert joints.num_rows == n and joints.column_names == ["time_s", "frame"]
    # what retarget reads from ingest is there
    from stages.retarget import read_segments
    time_s, rotations, pelvis_pos, pelvis_quat = read_segments(outcome.stage_dir / "xsens_segments.parquet",
                                                               list(XSENS_SEGMENTS))
    assert len(time_s) == n and set(rotations) == set(XSENS_SEGMENTS)
    assert np.all(np.isfinite(pelvis_quat))


def test_stage_ingest_xsens_bvh_name_is_accepted(tmp_path):
    demo = tmp_path / "demo"
    demo.mkdir()
    write_bvh(demo / "xsens.bvh", cmu_skeleton(), n_frames=5)
    _scene(demo)
    outcome = run_stage("ingest", demo, out_root=tmp_path / "out")
    assert outcome.manifest["summary"]["xsens"]["frames"] == 5


def test_stage_ingest_with_mvnx_and_bvh_is_an_input_error(tmp_path):
    demo = tmp_path / "demo"
    demo.mkdir()
    write_bvh(demo / "demo.bvh", cmu_skeleton(), n_frames=5)
    write_mvnx(demo / "xsens.mvnx", n_frames=5)
    _scene(demo)
    with pytest.raises(InputError, match="xsens.mvnx and demo.bvh"):
        run_stage("ingest", demo, out_root=tmp_path / "out")
    assert not (tmp_path / "out" / "demo" / "ingest" / "xsens_segments.parquet").exists()


def test_stage_ingest_with_two_bvh_files_is_an_input_error(tmp_path):
    demo = tmp_path / "demo"
    demo.mkdir()
    write_bvh(demo / "demo.bvh", cmu_skeleton(), n_frames=5)
    write_bvh(demo / "xsens.bvh", cmu_skeleton(), n_frames=5)
    _scene(demo)
    with pytest.raises(InputError, match="xsens.bvh and demo.bvh: keep exactly one suit recording"):
        run_stage("ingest", demo, out_root=tmp_path / "out")


def test_stage_ingest_bad_bvh_names_the_file(tmp_path):
    demo = tmp_path / "demo"
    demo.mkdir()
    good = write_bvh(demo / "demo.bvh", cmu_skeleton(), n_frames=5).read_text()
    (demo / "demo.bvh").write_text(good.replace("Frames: 5", "Frames: 7"))
    _scene(demo)
    with pytest.raises(InputError, match=r"demo\.bvh:\d+, frame 5"):
        run_stage("ingest", demo, out_root=tmp_path / "out")


def test_sfu_crawl_runs_through_contacts_and_retarget(tmp_path):
    """The real crawl as a demo: hands and knees found on the floor, and retarget runs on the BVH segments."""
    demo = tmp_path / "crawl"
    demo.mkdir()
    (demo / "demo.bvh").symlink_to(realdata(SFU))
    _scene(demo, translation=(-6.0, 0.0, 0.0))   # far from the table: the floor is the only surface reached
    out = tmp_path / "out"
    config = load_config()   # the defaults: contact points from the real skeleton's own bones
    assert run_stage("ingest", demo, out_root=out, config=config).manifest["status"] == "ok"
    detected = run_stage("contacts", demo, out_root=out, config=config)
    assert detected.manifest["status"] == "ok"
    contacts = pq.read_table(detected.stage_dir / "contacts.parquet").to_pandas()
    on_floor = contacts[contacts.in_contact & (contacts.surface == "floor")].groupby("link").size() / 120.0
    for link in ("LHand", "RHand", "LKnee", "RKnee"):
        assert on_floor.get(link, 0.0) > 1.5, on_floor   # seconds
    retarget = run_stage("retarget", demo, out_root=out, config=config)
    assert retarget.manifest["status"] == "ok" and retarget.manifest["summary"]["frames"] == 1575
    joints = pq.read_table(retarget.stage_dir / "coman_joints.parquet").to_pandas()
    assert len(joints) == 1575 and np.isfinite(joints.drop(columns="time_s").select_dtypes("number").to_numpy()).all()


def test_sfu_crawl_with_one_fixed_point_per_link_misses_the_standing_feet(tmp_path):
    """A fixed body-height point per link (the defaults before the bone candidates) misses the real person's feet:
    an airborne stage, named."""
    demo = tmp_path / "crawl"
    demo.mkdir()
    (demo / "demo.bvh").symlink_to(realdata(SFU))
    _scene(demo, translation=(-6.0, 0.0, 0.0))
    run_stage("ingest", demo, out_root=tmp_path / "out")
    config = load_config()
    fixed = {"LFoot": [-0.020, 0.000, -0.039], "RFoot": [-0.020, 0.000, -0.039], "LHand": [0.000, 0.040, -0.006],
             "RHand": [0.000, -0.040, -0.006], "LElbow": [0.000, 0.015, -0.017], "RElbow": [0.000, -0.015, -0.017],
             "LKnee": [0.027, 0.000, -0.017], "RKnee": [0.027, 0.000, -0.017]}
    for link, point in fixed.items():
        config["contacts"]["link_points"][link]["candidates"] = {"point": point}
    with pytest.raises(InputError, match=r"has no contact for \d\.\d+ s \(more than contacts.max_no_contact_s"):
        run_stage("contacts", demo, out_root=tmp_path / "out", config=config)

