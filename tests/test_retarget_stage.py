"""The retarget stage through the runner, on ingest and contacts folders made by hand:
a human moving arms, trunk and legs (one elbow bending beyond COMAN's limit, one
fast jerk of the trunk), and two contact stages."""

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import models
import schemas.retarget as S
from mcplan.artifacts import parquet_metadata, sha256_file
from mcplan.mcap_io import read_messages, summarize_mcap
from schemas import BASE_COLUMNS
from schemas.contacts import CONTACT_POINTS_SCHEMA, CONTACT_STAGES_SCHEMA
from schemas.ingest import segment_columns
from stages.retarget import rotations as rot
from stages.runner import run_stage

SCENE = """human:
  body_height: 1.75
  obstacle: {size: [0.8, 3.8, 0.65]}
robot:
  obstacle: {size: [0.8, 1.2, 0.25]}
  start_distance: 0.22
"""
RATE = 100.0
DURATION = 4.0
X, Y, Z = np.eye(3)
SEGMENTS = ("Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "RightShoulder", "RightUpperArm", "RightForeArm",
            "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand", "RightUpperLeg",
            "RightLowerLeg", "RightFoot", "RightToe", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe")
PELVIS_START = np.array([-0.6, 0.3, 0.93])


def motion():
    """time_s and world rotations of every segment: reaching forward with bending elbows and knees."""
    t = np.arange(int(DURATION * RATE)) / RATE
    phase = np.sin(np.pi * t / DURATION) ** 2                        # 0 -> 1 -> 0
    trunk = np.radians(25.0) * phase + np.radians(8.0) * (t > 3.0)   # a sudden 8° jerk at 3 s
    shoulder = np.radians(100.0) * phase
    elbow = np.radians(150.0) * phase                                # beyond COMAN's 135°
    hip, knee = np.radians(50.0) * phase, np.radians(80.0) * phase
    R = lambda axis, a: rot.axis_angle(axis, a)                      # noqa: E731
    rotations = {s: np.broadcast_to(np.eye(3), (len(t), 3, 3)).copy() for s in SEGMENTS}
    rotations.update({"L5": R(Y, trunk / 3), "L3": R(Y, trunk / 2), "T12": R(Y, 2 * trunk / 3), "T8": R(Y, trunk)})
    for side, down, flex in (("Right", 1.0, 1.0), ("Left", -1.0, -1.0)):
        upper = R(Y, trunk - shoulder) @ R(X, np.full(len(t), down * np.pi / 2))
        rotations[f"{side}UpperArm"] = upper
        rotations[f"{side}ForeArm"] = upper @ R(Z, flex * elbow)
        rotations[f"{side}Hand"] = rotations[f"{side}ForeArm"]
        thigh = R(Y, -hip)
        rotations[f"{side}UpperLeg"] = thigh
        rotations[f"{side}LowerLeg"] = R(Y, knee - hip)
    return t, rotations


def fake_upstream(out_root):
    t, rotations = motion()
    columns = {"time_s": t, "frame": np.arange(len(t))}
    for s in SEGMENTS:
        quat = rot.matrix_to_quat(rotations[s])
        position = PELVIS_START + np.outer(t / DURATION, [0.1, 0.0, -0.2]) if s == "Pelvis" else np.zeros((len(t), 3))
        for name, values in zip(segment_columns(s), np.hstack([position, quat]).T):
            columns[name] = values
    _write(out_root / "ingest", {"xsens_segments.parquet": pa.Table.from_pydict(columns)})
    stages = pa.Table.from_pylist([
        {"contact_stage": 0, "t_start": 0.0, "t_end": 2.0, "contacts": ["LFoot", "RFoot"], "surfaces": ["floor", "floor"],
         "support": ["LFoot", "RFoot"], "added": [], "removed": [], "reference_link": "RFoot",
         "high": ["LFoot", "RFoot"], "low": [], "dominant": ["LFoot", "RFoot"], "weights": [1.0, 1.0]},
        {"contact_stage": 1, "t_start": 2.0, "t_end": DURATION, "contacts": ["LFoot", "RFoot", "LHand"],
         "surfaces": ["floor", "floor", "obstacle_top"], "support": ["LFoot", "RFoot"], "added": ["LHand"], "removed": [],
         "reference_link": "RFoot", "high": ["LFoot", "RFoot"], "low": ["LHand"],
         "dominant": ["LFoot", "RFoot", "LHand"], "weights": [1.0, 1.0, 1.0]},
    ], schema=CONTACT_STAGES_SCHEMA)
    rows = []
    for stage in (0, 1):
        rows += [{"contact_stage": stage, "link": "LFoot", "surface": "floor", "x": -0.55, "y": 0.40, "z": 0.0},
                 {"contact_stage": stage, "link": "RFoot", "surface": "floor", "x": -0.55, "y": 0.20, "z": 0.0}]
    rows.append({"contact_stage": 1, "link": "LHand", "surface": "obstacle_top", "x": 0.30, "y": 0.45, "z": 0.65})
    rows.append({"contact_stage": 1, "link": "RHand", "surface": "obstacle_front", "x": 0.0, "y": 0.1, "z": 0.40})
    for r in rows:
        r.update({"nx": 0.0, "ny": 0.0, "nz": 1.0, "samples": 10, "spread_m": 0.001})
    points = pa.Table.from_pylist(rows, schema=CONTACT_POINTS_SCHEMA)
    _write(out_root / "contacts", {"contact_stages.parquet": stages, "contact_points.parquet": points})
    return t, rotations


def _write(folder, tables):
    folder.mkdir(parents=True)
    for name, table in tables.items():
        pq.write_table(table, folder / name)
    manifest = {"status": "ok", "outputs": {name: sha256_file(folder / name) for name in tables}}
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.fixture(scope="module")
def stage_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("retarget_stage")
    demo = root / "reach_demo"
    demo.mkdir()
    (demo / "scene.yaml").write_text(SCENE)
    out = root / "out"
    t, rotations = fake_upstream(out)
    outcome = run_stage("retarget", demo, out_root=out)
    return demo, out, outcome, t


@pytest.fixture(scope="module")
def robot():
    return models.load_robot()


def test_artifacts_and_manifest(stage_run):
    _, _, outcome, t = stage_run
    assert outcome.status == "ran"
    assert outcome.stage_dir.parts[-2:] == ("robot_h0.250", "retarget")
    assert set(outcome.manifest["outputs"]) == {S.COMAN_JOINTS, S.POSTURE_HINTS, S.CONTACT_REFS, S.MCAP}
    assert outcome.manifest["summary"]["frames"] == len(t)


def test_joint_trajectories_within_position_and_velocity_limits(stage_run, robot):
    _, _, outcome, t = stage_run
    table = pq.read_table(outcome.stage_dir / S.COMAN_JOINTS)
    assert table.schema.names == S.coman_joints_schema(robot.joint_names).names
    df = table.to_pandas()
    q = df[robot.joint_names].to_numpy()
    assert len(df) == len(t) and np.isfinite(q).all()
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    assert (np.abs(np.diff(q, axis=0)) * RATE).max() <= 4.0 + 1e-9
    np.testing.assert_allclose(df["time_s"], t)


def test_clamps_are_flagged_and_reported(stage_run, robot):
    _, _, outcome, _ = stage_run
    path = outcome.stage_dir / S.COMAN_JOINTS
    df = pd.read_parquet(path)
    report = parquet_metadata(path)["clamp_report"]
    # the elbows bend to 150°; COMAN's straight arm already has its elbow at -8.7° (its bones lean off
    # the link axes), so the exact map asks for 158.7°, 23.7° past COMAN's 135°
    for elbow in ("RElbj", "LElbj"):
        assert report[elbow]["max_violation_rad"] == pytest.approx(np.radians(150 + 8.66 - 135), abs=0.01)
        assert 0.05 < report[elbow]["fraction_position"] < 0.5
        assert df[S.clamped_column(elbow)].mean() == pytest.approx(report[elbow]["fraction_clamped"], abs=1e-6)
        assert df[S.mapped_column(elbow)].min() == pytest.approx(-np.radians(150 + 8.66), abs=0.01)
    summary = outcome.manifest["summary"]["clamped"]
    assert summary["RElbj"][1] == pytest.approx(report["RElbj"]["max_violation_rad"], abs=1e-4)
    assert "WaistYaw" not in summary                                  # never touched: not listed
    # the 8° trunk jerk at 3 s exceeds 4 rad/s: the waist is velocity-limited there, and only there
    sag = df[S.clamped_column("WaistSag")].to_numpy()
    times = df["time_s"].to_numpy()[sag]
    assert report["WaistSag"]["fraction_velocity"] > 0 and report["WaistSag"]["max_violation_rad"] == 0
    assert times.min() > 2.9 and times.max() < 3.1


def test_posture_hints_per_stage(stage_run, robot):
    _, _, outcome, _ = stage_run
    hints = pd.read_parquet(outcome.stage_dir / S.POSTURE_HINTS)
    joints = pd.read_parquet(outcome.stage_dir / S.COMAN_JOINTS)
    assert hints["contact_stage"].tolist() == [0, 1]
    assert list(hints.columns) == S.posture_hints_schema(robot.joint_names).names
    start = hints.iloc[0]
    assert (start["base_x"], start["base_y"]) == (pytest.approx(-0.22), pytest.approx(0.0))
    assert np.linalg.norm(start[list(BASE_COLUMNS[3:])].to_numpy(float)) == pytest.approx(1.0)
    # stage 1 spans 2..4 s: its hint averages 2.7..3.3 s
    window = joints[(joints["time_s"] >= 2.7 - 1e-9) & (joints["time_s"] <= 3.3 + 1e-9)]
    np.testing.assert_allclose(hints.iloc[1][robot.joint_names].to_numpy(float),
                               window[robot.joint_names].mean().to_numpy(), atol=1e-12)


def test_contact_refs_scaled_onto_the_robot_obstacle(stage_run):
    _, _, outcome, _ = stage_run
    refs = pd.read_parquet(outcome.stage_dir / S.CONTACT_REFS)
    scaling = parquet_metadata(outcome.stage_dir / S.CONTACT_REFS)["scaling"]
    s = scaling["scale"]
    assert s == pytest.approx(0.5168 / (0.52 * 1.75), abs=1e-3)      # COMAN hip height / human hip height
    anchor = scaling["anchor_xy"]                                     # the human pelvis at mid-C0 (1 s)
    assert anchor == pytest.approx([-0.6 + 0.1 * 1.0 / DURATION, 0.3], abs=1e-3)
    hand = refs[(refs["contact_stage"] == 1) & (refs["link"] == "LHand")].iloc[0]
    assert (hand["x"], hand["z"]) == (pytest.approx(s * 0.30), pytest.approx(0.25))
    assert hand["y"] == pytest.approx(s * (0.45 - 0.3))
    assert (hand["nx"], hand["ny"], hand["nz"]) == (0.0, 0.0, 1.0)
    foot = refs[(refs["contact_stage"] == 0) & (refs["link"] == "LFoot")].iloc[0]
    assert foot["x"] == pytest.approx(-0.22 + s * (-0.55 - anchor[0]))
    assert foot["z"] == 0.0 and foot["x"] < -0.12
    front = refs[refs["link"] == "RHand"].iloc[0]                     # 0.40 m up a 0.65 m face
    assert (front["x"], front["z"]) == (0.0, pytest.approx(0.40 / 0.65 * 0.25))
    assert (front["nx"], front["nz"]) == (-1.0, 0.0)


def test_mcap_plays_coman_through_the_demonstration(stage_run, robot):
    _, _, outcome, t = stage_run
    summary = summarize_mcap(outcome.stage_dir / S.MCAP)
    topics = summary["topics"]
    assert topics[S.TOPIC_LINKS]["schema"] == "foxglove.FrameTransforms"
    assert topics[S.TOPIC_JOINTS]["schema"] == "foxglove.JointStates"
    assert topics[S.TOPIC_SCENE]["schema"] == "foxglove.SceneUpdate"
    assert topics[S.TOPIC_LINKS]["messages"] == pytest.approx(DURATION * 30, abs=2)
    assert summary["end_s"] == pytest.approx(t[-1] - t[0], abs=1e-6)
    _, _, first = next(read_messages(outcome.stage_dir / S.MCAP, S.TOPIC_LINKS))
    parents = {tf["child_frame_id"]: tf["parent_frame_id"] for tf in first["transforms"]}
    assert {"Waist", "DWYTorso", "LElb", "RLowLeg", "l_sole"} <= set(parents)
    assert parents["Waist"] == S.WORLD_FRAME and parents["LElb"] == "LShy" and parents["l_sole"] == "LFoot"
    # chaining the tree from the obstacle frame puts the Waist at the scaled pelvis of the first frame
    waist = next(tf for tf in first["transforms"] if tf["child_frame_id"] == "Waist")
    assert waist["translation"]["z"] == pytest.approx(0.93 * 0.5168 / (0.52 * 1.75), abs=1e-3)
    _, _, joints = next(read_messages(outcome.stage_dir / S.MCAP, S.TOPIC_JOINTS))
    assert [j["name"] for j in joints["joints"]] == list(robot.joint_names)


def test_second_run_is_a_cache_hit(stage_run):
    demo, out, first, _ = stage_run
    again = run_stage("retarget", demo, out_root=out)
    assert again.status == "cached"
    assert again.manifest["outputs"] == first.manifest["outputs"]


def test_missing_segment_columns_and_missing_frames(tmp_path):
    from mcplan.errors import StageError
    from stages.retarget import fill_missing, read_segments
    t, rotations = motion()
    columns = {"time_s": t}
    for s in ("Pelvis", "T8"):
        for name, values in zip(segment_columns(s), np.hstack([np.zeros((len(t), 3)),
                                                              rot.matrix_to_quat(rotations[s])]).T):
            columns[name] = values
    path = tmp_path / "xsens_segments.parquet"
    pq.write_table(pa.Table.from_pydict(columns), path)
    with pytest.raises(StageError, match="RightUpperArm_qw"):
        read_segments(path, ["Pelvis", "T8", "RightUpperArm"])
    # frames without an orientation take the angle interpolated from their neighbours
    q = np.array([[0.0, 1.0], [np.nan, np.nan], [0.2, 3.0]])
    np.testing.assert_allclose(fill_missing(q, path), [[0.0, 1.0], [0.1, 2.0], [0.2, 3.0]])
    with pytest.raises(StageError):
        fill_missing(np.full((3, 1), np.nan), path)


def test_a_demo_without_xsens_fails_clearly(tmp_path):
    from mcplan.errors import StageError
    demo = tmp_path / "markers_only"
    demo.mkdir()
    (demo / "scene.yaml").write_text(SCENE)
    out = tmp_path / "out"
    fake_upstream(out)
    (out / "ingest" / "xsens_segments.parquet").unlink()
    (out / "ingest" / "manifest.json").write_text(json.dumps({"status": "ok", "outputs": {}}))
    with pytest.raises(StageError, match="no xsens.mvnx"):
        run_stage("retarget", demo, out_root=out)
    assert not (out / "robot_h0.250" / "retarget").exists()
