"""The ingest stage end to end on demo folders with a known truth (tests/helpers/ingest_files.py)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from mcplan.artifacts import parquet_metadata
from mcplan.config import load_config
from mcplan.errors import InputError
from mcplan.mcap_io import read_messages, summarize_mcap
from stages.ingest import frames as F
from stages.runner import run_stage
from helpers.ingest_files import MARKER_SEGMENTS, SEGMENTS, write_demo

DURATION_S, XSENS_HZ, OPTITRACK_HZ = 8.0, 100.0, 120.0


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    base = tmp_path_factory.mktemp("both")
    truth = write_demo(base / "demo", duration_s=DURATION_S, xsens_rate=XSENS_HZ, optitrack_rate=OPTITRACK_HZ)
    outcome = run_stage("ingest", base / "demo", out_root=base / "out")
    return truth, outcome, base


def _table(outcome, name):
    return pq.read_table(outcome.stage_dir / name).to_pandas()


def test_artifacts_and_manifest(both):
    _, outcome, _ = both
    assert outcome.status == "ran" and outcome.manifest["status"] == "ok"
    assert sorted(outcome.manifest["outputs"]) == ["ingest.mcap", "markers.parquet", "xsens_joints.parquet",
                                                   "xsens_segments.parquet"]


def test_clock_offset_matches_truth_within_2_ms(both):
    truth, outcome, _ = both
    summary = outcome.manifest["summary"]
    assert summary["clock_offset_s"] == pytest.approx(truth.clock_offset_s, abs=0.002)
    # the speed correlation alone lands within two grid steps; the joint fit refines it
    assert summary["xsens_to_obstacle"]["clock_offset_correlation_s"] == pytest.approx(truth.clock_offset_s, abs=0.011)


def test_xsens_to_obstacle_transform_matches_truth(both):
    truth, outcome, _ = both
    pose = outcome.manifest["summary"]["xsens_to_obstacle"]
    assert pose["method"] == "registered to OptiTrack markers"
    assert pose["yaw_deg"] == pytest.approx(truth.xsens_yaw_deg, abs=0.05)
    assert np.linalg.norm(np.array(pose["translation"]) - truth.xsens_translation) < 0.002
    assert pose["rms_m"] < 0.0025  # 1 mm noise per axis: about 1.7 mm in 3D
    assert pose["marker_segments"] == MARKER_SEGMENTS
    for marker, offset in truth.marker_offsets.items():
        assert np.linalg.norm(np.array(pose["marker_offsets_m"][marker]) - offset) < 0.002


def test_markers_in_obstacle_frame_within_3_mm_rms_of_truth(both):
    truth, outcome, _ = both
    markers = _table(outcome, "markers.parquet")
    for name, true_xyz in truth.markers_obstacle.items():
        xyz = markers[[f"{name}_x", f"{name}_y", f"{name}_z"]].to_numpy()
        seen = (markers[f"{name}_valid"] | markers[f"{name}_filled"]).to_numpy()
        rms = np.sqrt(np.mean(np.sum((xyz[seen] - true_xyz[seen]) ** 2, axis=1)))
        assert rms < 0.003, f"{name}: {rms * 1000:.2f} mm"


def test_no_frame_dropped_and_marker_time_on_the_xsens_clock(both):
    truth, outcome, _ = both
    markers = _table(outcome, "markers.parquet")
    segments = _table(outcome, "xsens_segments.parquet")
    assert len(markers) == len(truth.optitrack_time_s) == outcome.manifest["summary"]["optitrack"]["frames"]
    assert len(segments) == int(DURATION_S * XSENS_HZ) and segments["frame"].tolist() == list(range(len(segments)))
    offset = outcome.manifest["summary"]["clock_offset_s"]
    assert np.allclose(markers["optitrack_time_s"], np.arange(len(markers)) / OPTITRACK_HZ)
    assert np.allclose(markers["time_s"], markers["optitrack_time_s"] + offset)
    meta = parquet_metadata(outcome.stage_dir / "markers.parquet")
    assert meta["clock"] == "xsens" and meta["clock_offset_s"] == pytest.approx(offset)
    assert meta["frame"] == "obstacle" and meta["stage"] == "ingest"


def test_short_gaps_filled_long_and_edge_gaps_missing(both):
    _, outcome, _ = both
    m = _table(outcome, "markers.parquet")
    # 5 frames (42 ms) and 10 frames (83 ms) at 120 Hz: filled; 100 frames (0.83 s): missing; frames 0-3: edge
    assert m["LHand_filled"][50:55].all() and not m["LHand_valid"][50:55].any()
    assert m["RElbow_filled"][120:130].all()
    assert not m["LHand_filled"][300:400].any() and m["LHand_x"][300:400].isna().all()
    assert not m["LFoot_filled"][0:4].any() and m["LFoot_x"][0:4].isna().all()
    assert not (m["LHand_valid"] & m["LHand_filled"]).any()
    assert outcome.manifest["summary"]["optitrack"]["samples_filled"] == 15


def test_segments_in_obstacle_frame_and_joint_angles_in_radians(both):
    truth, outcome, base = both
    from helpers.ingest_files import Motion
    segments = _table(outcome, "xsens_segments.parquet")
    pos, quat = Motion(3).pose(segments["time_s"].to_numpy())
    R = F.yaw_matrix(np.radians(truth.xsens_yaw_deg))
    pelvis = segments[["Pelvis_x", "Pelvis_y", "Pelvis_z"]].to_numpy()
    assert np.abs(pelvis - (pos[:, 0] @ R.T + truth.xsens_translation)).max() < 0.003
    q = segments[["LeftHand_qw", "LeftHand_qx", "LeftHand_qy", "LeftHand_qz"]].to_numpy()
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5) and (q[:, 0] >= 0).all()
    assert [c for c in segments.columns if c.endswith("_qw")] == [f"{s}_qw" for s in SEGMENTS]
    joints = _table(outcome, "xsens_joints.parquet")
    degrees = np.degrees(np.sin(segments["time_s"].to_numpy() * 0.05))  # first jointAngle value, as written
    assert np.abs(joints.iloc[:, 2].to_numpy() - np.radians(np.round(degrees, 6))).max() < 1e-7
    assert joints.shape == (len(segments), 2 + 22 * 3)


def test_mcap_has_markers_obstacle_and_segment_transforms(both):
    truth, outcome, _ = both
    summary = summarize_mcap(outcome.stage_dir / "ingest.mcap")
    topics = summary["topics"]
    assert topics["/markers"] == {"schema": "foxglove.SceneUpdate", "messages": len(truth.optitrack_time_s)}
    assert topics["/obstacle"] == {"schema": "foxglove.SceneUpdate", "messages": 1}
    assert topics["/xsens/segments"] == {"schema": "foxglove.FrameTransforms", "messages": int(DURATION_S * XSENS_HZ)}
    _, t, first = next(read_messages(outcome.stage_dir / "ingest.mcap", "/xsens/segments"))
    assert t == 0.0 and len(first["transforms"]) == 23 and first["transforms"][0]["parent_frame_id"] == "obstacle"


def test_unchanged_inputs_are_cached_and_a_forced_rerun_is_byte_identical(both):
    _, outcome, base = both
    again = run_stage("ingest", base / "demo", out_root=base / "out")
    assert again.status == "cached"
    forced = run_stage("ingest", base / "demo", out_root=base / "out", force=True)
    assert forced.manifest["outputs"] == outcome.manifest["outputs"]


def test_xsens_alone_uses_the_scene_pose(tmp_path):
    write_demo(tmp_path / "demo", duration_s=2.0, with_optitrack=False)
    outcome = run_stage("ingest", tmp_path / "demo", out_root=tmp_path / "out")
    pose = outcome.manifest["summary"]["xsens_to_obstacle"]
    assert pose["method"] == "scene.yaml" and pose["yaw_deg"] == pytest.approx(12.0)
    assert pose["translation"] == pytest.approx([-0.9, 0.1, 0.0]) and outcome.manifest["summary"]["clock_offset_s"] is None
    assert pq.read_table(outcome.stage_dir / "markers.parquet").num_rows == 0
    from helpers.ingest_files import Motion
    segments = _table(outcome, "xsens_segments.parquet")
    pos, _ = Motion(3).pose(segments["time_s"].to_numpy())
    expected = pos[:, 0] @ F.yaw_matrix(np.radians(12.0)).T + np.array([-0.9, 0.1, 0.0])
    assert np.abs(segments[["Pelvis_x", "Pelvis_y", "Pelvis_z"]].to_numpy() - expected).max() < 1e-6


def test_optitrack_alone_stays_on_its_own_clock(tmp_path):
    truth = write_demo(tmp_path / "demo", duration_s=2.0, with_xsens=False)
    outcome = run_stage("ingest", tmp_path / "demo", out_root=tmp_path / "out")
    markers = _table(outcome, "markers.parquet")
    assert np.allclose(markers["time_s"], truth.optitrack_time_s)
    assert parquet_metadata(outcome.stage_dir / "markers.parquet")["clock"] == "optitrack"
    assert pq.read_table(outcome.stage_dir / "xsens_segments.parquet").num_rows == 0
    corner = markers[["TableCorner_x", "TableCorner_y", "TableCorner_z"]].to_numpy()
    assert np.abs(np.nanmean(corner, axis=0) - [0.0, 1.9, 0.65]).max() < 0.001


def test_without_body_markers_the_scene_pose_is_used_and_markers_keep_their_clock(tmp_path):
    truth = write_demo(tmp_path / "demo", duration_s=2.0, body_markers=False)
    outcome = run_stage("ingest", tmp_path / "demo", out_root=tmp_path / "out")
    summary = outcome.manifest["summary"]
    assert summary["xsens_to_obstacle"]["method"] == "scene.yaml" and summary["clock_offset_s"] is None
    assert summary["markers_clock"] == "optitrack"
    markers = _table(outcome, "markers.parquet")
    assert np.allclose(markers["time_s"], truth.optitrack_time_s)
    assert parquet_metadata(outcome.stage_dir / "markers.parquet")["clock"] == "optitrack"
    assert parquet_metadata(outcome.stage_dir / "xsens_segments.parquet")["clock"] == "xsens"


def test_mvnx_without_positions_cannot_be_placed(tmp_path):
    write_demo(tmp_path / "demo", duration_s=1.0, with_optitrack=False, mvnx_streams=("orientation",))
    with pytest.raises(InputError, match=r"xsens.mvnx: the MVNX file has no <position> stream"):
        run_stage("ingest", tmp_path / "demo", out_root=tmp_path / "out")
    assert not (tmp_path / "out" / "ingest").exists()


def test_mcplan_stage_ingest_runs_through_the_runner(tmp_path):
    write_demo(tmp_path / "demo", duration_s=3.0)
    mcplan = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "mcplan"
    cmd = [str(mcplan), "stage", "ingest", str(tmp_path / "demo"), "--out", str(tmp_path / "out")]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr
    assert first.stdout.startswith("ingest: done in") and '"clock_offset_s": 0.43' in first.stdout
    assert sorted(p.name for p in (tmp_path / "out" / "ingest").iterdir()) == [
        "ingest.mcap", "manifest.json", "markers.parquet", "xsens_joints.parquet", "xsens_segments.parquet"]
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert second.returncode == 0 and second.stdout.startswith("ingest: up to date")


# -- the pieces -------------------------------------------------------------------------

def test_fill_gaps_bounds_and_flags():
    t = np.arange(40, dtype=float)
    xyz = np.column_stack([t, t ** 2 / 40, np.sin(t / 5)])
    valid = np.ones(40, dtype=bool)
    valid[[0, 1]] = False          # edge gap: never filled
    valid[10:13] = False           # 3 frames: filled
    valid[20:30] = False           # 10 frames: too long for max 4
    out, filled = F.fill_gaps(np.where(valid[:, None], xyz, np.nan), valid, 4, "cubic")
    assert filled.tolist() == [i in (10, 11, 12) for i in range(40)]
    assert np.abs(out[10:13] - xyz[10:13]).max() < 0.01
    assert np.isnan(out[20:30]).all() and np.isnan(out[:2]).all()
    linear, _ = F.fill_gaps(np.where(valid[:, None], xyz, np.nan), valid, 4, "linear")
    assert linear[11, 0] == pytest.approx(11.0)


def test_obstacle_frame_from_corner_and_edges_and_from_positions():
    obstacle = {"size": [0.8, 3.8, 0.65], "markers": ["C", "A", "B"], "corner_marker_position": [0.0, 1.9, 0.65]}
    true_R, true_t = F.yaw_matrix(np.radians(-40.0)), np.array([0.3, -2.0, 0.0])
    in_obstacle = {"C": np.array([0.0, 1.9, 0.65]), "A": np.array([0.0, -1.2, 0.65]), "B": np.array([0.6, 1.9, 0.65])}
    world = {k: true_R.T @ (v - true_t) for k, v in in_obstacle.items()}
    frame = F.obstacle_frame_from_table(world, obstacle)
    assert frame.method == "corner_and_edges" and np.allclose(frame.R, true_R) and np.allclose(frame.t, true_t)
    frame = F.obstacle_frame_from_table(world, {**obstacle, "marker_positions": {"A": [0.0, -1.2, 0.65],
                                                                                 "B": [0.6, 1.9, 0.65]}})
    assert frame.method == "marker_positions" and np.allclose(frame.R, true_R) and frame.residual_m < 1e-9


def test_y_up_becomes_z_up_right_handed():
    R = F.up_axis_rotation("y")
    assert np.allclose(R @ [0, 1, 0], [0, 0, 1]) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.linalg.det(F.up_axis_rotation("x")) == pytest.approx(1.0)


@pytest.mark.parametrize("true_offset", [1.25, -3.2])
def test_clock_offset_sign_follows_design(true_offset):
    """OptiTrack starting 1.25 s after Xsens gives +1.25 s: Xsens time t is OptiTrack time t - 1.25."""
    rng = np.random.default_rng(5)
    t_x = np.arange(0, 20, 0.01)
    bursts = np.cumsum(rng.normal(0, 1, (len(t_x), 3)), axis=0) * 0.01
    point = {"Seg": bursts}
    t_o = np.arange(0, 15, 1 / 120)
    t_o = t_o[(t_o + true_offset > 0) & (t_o + true_offset < 20)]
    seen = np.column_stack([np.interp(t_o + true_offset, t_x, bursts[:, k]) for k in range(3)])
    params = load_config()["ingest"]
    (best, *_) = F.estimate_clock_offset(t_x, point, t_o, {"M": (seen, np.ones(len(t_o), bool))}, params)
    assert best.offset_s == pytest.approx(true_offset, abs=0.005) and best.marker_segments["M"] == ["Seg"]


def test_full_rotation_registration_and_gap_length_are_parameters(tmp_path):
    truth = write_demo(tmp_path / "demo", duration_s=4.0)
    config = load_config(sets=["ingest.registration_dof=6", "ingest.max_gap_fill_s=0.05"])
    outcome = run_stage("ingest", tmp_path / "demo", out_root=tmp_path / "out", config=config)
    pose = outcome.manifest["summary"]["xsens_to_obstacle"]
    R = np.array(pose["rotation"])
    assert np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))) < 0.2  # the fitted tilt stays near zero
    assert pose["yaw_deg"] == pytest.approx(truth.xsens_yaw_deg, abs=0.1)
    markers = _table(outcome, "markers.parquet")
    # 0.05 s at 120 Hz is 6 frames: the 5-frame LHand gap is filled, the 10-frame RElbow gap is not
    assert markers["LHand_filled"][50:55].all() and not markers["RElbow_filled"].any()
