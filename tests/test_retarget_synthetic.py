"""Acceptance on the committed synthetic demos: ingest -> contacts -> retarget through the runner,
compared with the generator's ground truth (truth/segments.parquet: the skeleton's true segment poses).

Directions are compared in the pelvis frame (COMAN's Waist = the human's Pelvis): COMAN's from
forward kinematics of the retargeted joints, the human's from the true segment origins (joint
centres), on the frames where no joint that moves the bone (waist included for the arms) was
clamped or velocity-limited.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

import schemas.retarget as S
from mcplan.artifacts import parquet_metadata
from schemas import BASE_COLUMNS
from stages.retarget.rotations import quat_to_matrix
from stages.runner import run_stage

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
WAIST = ["WaistLat", "WaistSag", "WaistYaw"]
# bone: (human start/end segment, COMAN start/end frame, COMAN joints that move it relative to the pelvis)
BONES = {
    "right upper arm": (("RightUpperArm", "RightForeArm"), ("RShr", "RElb"), WAIST + ["RShSag", "RShLat", "RShYaw"]),
    "right forearm": (("RightForeArm", "RightHand"), ("RElb", "r_wrist"),
                      WAIST + ["RShSag", "RShLat", "RShYaw", "RElbj"]),
    "left upper arm": (("LeftUpperArm", "LeftForeArm"), ("LShr", "LElb"), WAIST + ["LShSag", "LShLat", "LShYaw"]),
    "left forearm": (("LeftForeArm", "LeftHand"), ("LElb", "l_wrist"), WAIST + ["LShSag", "LShLat", "LShYaw", "LElbj"]),
    "right thigh": (("RightUpperLeg", "RightLowerLeg"), ("RThighUpLeg", "RLowLeg"), ["RHipSag", "RHipLat", "RHipYaw"]),
    "right shin": (("RightLowerLeg", "RightFoot"), ("RLowLeg", "RFoot"), ["RHipSag", "RHipLat", "RHipYaw", "RKneeSag"]),
    "left thigh": (("LeftUpperLeg", "LeftLowerLeg"), ("LThighUpLeg", "LLowLeg"), ["LHipSag", "LHipLat", "LHipYaw"]),
    "left shin": (("LeftLowerLeg", "LeftFoot"), ("LLowLeg", "LFoot"), ["LHipSag", "LHipLat", "LHipYaw", "LKneeSag"]),
}
DEMOS = ("table_climb", "table_climb_small")
pytestmark = pytest.mark.slow  # ingest, contacts and retarget on both full sample demos


@pytest.fixture(scope="module", params=DEMOS)
def demo(request, tmp_path_factory):
    folder = RAW / request.param
    import models
    out = tmp_path_factory.mktemp(request.param)
    for stage in ("ingest", "contacts"):
        run_stage(stage, folder, out_root=out)
    outcome = run_stage("retarget", folder, out_root=out)
    robot = models.load_robot()
    joints = pd.read_parquet(outcome.stage_dir / S.COMAN_JOINTS)
    truth = pd.read_parquet(folder / "truth" / "segments.parquet")
    return {"name": request.param, "outcome": outcome, "robot": robot, "joints": joints, "truth": truth,
            "coman": coman_bones(robot, joints[robot.joint_names].to_numpy())}


def coman_bones(robot, q) -> dict:
    """Per bone the (N, 3) unit direction in the Waist frame, from forward kinematics."""
    model, data = robot.model, robot.create_data()
    ids = {name: model.getFrameId(name) for bone in BONES.values() for name in bone[1]}
    out = {bone: np.empty((len(q), 3)) for bone in BONES}
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(model, data, robot.q_from_joints(joints=qi))
        for bone, (_, (a, b), _) in BONES.items():
            d = data.oMf[ids[b]].translation - data.oMf[ids[a]].translation
            out[bone][i] = d / np.linalg.norm(d)
    return out


def human_bone(truth: pd.DataFrame, start: str, end: str) -> np.ndarray:
    position = lambda s: truth[[f"{s}_x", f"{s}_y", f"{s}_z"]].to_numpy()  # noqa: E731
    pelvis = quat_to_matrix(truth[["Pelvis_qw", "Pelvis_qx", "Pelvis_qy", "Pelvis_qz"]].to_numpy())
    d = np.einsum("nji,nj->ni", pelvis, position(end) - position(start))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("bone", list(BONES))
def test_bone_directions_match_the_true_skeleton(demo, bone):
    (h_start, h_end), _, chain = BONES[bone]
    joints, truth = demo["joints"], demo["truth"]
    np.testing.assert_allclose(joints["time_s"], truth["time_s"], atol=1e-5)   # truth rounds to 1 µs
    unclamped = ~joints[[S.clamped_column(j) for j in chain]].to_numpy().any(axis=1)
    assert unclamped.mean() > 0.5, f"{bone}: only {unclamped.mean():.0%} of frames unclamped"
    cosine = np.einsum("ni,ni->n", human_bone(truth, h_start, h_end), demo["coman"][bone])
    error = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    assert error[unclamped].max() < 15.0, f"{bone}: {error[unclamped].max():.1f}° on an unclamped frame"


def test_no_sample_outside_limits_and_velocity_respected(demo):
    robot, joints = demo["robot"], demo["joints"]
    q = joints[robot.joint_names].to_numpy()
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    speed = np.abs(np.diff(q, axis=0)) / np.diff(joints["time_s"].to_numpy())[:, None]
    assert speed.max() <= 4.0 + 1e-9
    # kneeling on the table bends the knees past COMAN's 110°: reported, not hidden
    report = parquet_metadata(demo["outcome"].stage_dir / S.COMAN_JOINTS)["clamp_report"]
    for knee in ("LKneeSag", "RKneeSag"):
        assert report[knee]["fraction_position"] > 0.1 and report[knee]["max_violation_rad"] > 0.05
        assert joints[knee].max() == pytest.approx(robot.upper[robot.joint_names.index(knee)])


def test_hints_and_contact_refs_cover_every_stage(demo):
    stage_dir = demo["outcome"].stage_dir
    hints = pd.read_parquet(stage_dir / S.POSTURE_HINTS)
    refs = pd.read_parquet(stage_dir / S.CONTACT_REFS)
    assert hints["contact_stage"].tolist() == list(range(9))
    assert np.isfinite(hints[list(BASE_COLUMNS) + demo["robot"].joint_names].to_numpy()).all()
    height = 0.25
    on_top = refs[refs["surface"] == "obstacle_top"]
    assert len(on_top) > 0 and np.allclose(on_top["z"], height)
    assert on_top["x"].between(0.03, 0.77).all() and on_top["y"].abs().le(0.57).all()
    floor = refs[refs["surface"] == "floor"]
    assert np.allclose(floor["z"], 0.0) and (floor["x"] < -0.12).all()
    # every contact of every stage has a reference
    assert len(refs) == sum(len(c) for c in pd.read_parquet(
        demo["outcome"].stage_dir.parents[1] / "contacts" / "contact_stages.parquet")["contacts"])
