"""The joint map on a real Xsens MVN export (../shared/realdata): conventions checked against
the recording's own segment positions, which the map never reads (it uses orientations)."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stages.retarget.limits import apply_limits
from stages.retarget.mapping import XsensToComan
from stages.retarget.rotations import quat_to_matrix

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
MVNX = REALDATA / "mvnx" / "blender-mvnx-io_test_mocap.mvnx"
PARAMS = {"twist_from_hinge_deg": [10.0, 25.0], "limb_fit_weights": [1.0, 1.0], "limb_fit_iterations": 12, "limb_fit_tolerance_deg": 2.0, "limb_bone_passes": 1}
# segment (start, end) of each human bone, and the COMAN frames spanning the same bone
BONES = {
    "right upper arm": (("RightUpperArm", "RightForeArm"), ("RShr", "RElb")),
    "right forearm": (("RightForeArm", "RightHand"), ("RElb", "r_wrist")),
    "left upper arm": (("LeftUpperArm", "LeftForeArm"), ("LShr", "LElb")),
    "left forearm": (("LeftForeArm", "LeftHand"), ("LElb", "l_wrist")),
}
ARM_JOINTS = {"right": ("RShSag", "RShLat", "RShYaw", "RElbj"), "left": ("LShSag", "LShLat", "LShYaw", "LElbj")}


@pytest.fixture(scope="module")
def recording():
    if not MVNX.is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    from stages.ingest.mvnx import read_mvnx
    rec = read_mvnx(MVNX, streams=["orientation", "position"])
    index = {s: i for i, s in enumerate(rec.segments)}
    orientation, position = rec.segment_stream("orientation"), rec.segment_stream("position")
    rotations = {s: quat_to_matrix(orientation[:, i]) for s, i in index.items()}
    positions = {s: position[:, i] for s, i in index.items()}
    return rec.time_s, rotations, positions


@pytest.fixture(scope="module")
def robot():
    import models
    return models.load_robot()


@pytest.fixture(scope="module")
def retargeted(recording, robot):
    time_s, rotations, _ = recording
    joint_map = XsensToComan.from_robot(robot, PARAMS)
    exact, within = joint_map.map_within_limits(rotations)
    joints, report = apply_limits(exact, time_s, robot.lower, robot.upper, robot.velocity_limit, within=within)
    return exact, joints, report


def human_directions(recording, start, end):
    """Bone direction in the T8 frame, from the recording's segment origins (joint centres)."""
    _, rotations, positions = recording
    d = positions[end] - positions[start]
    d = np.einsum("nji,nj->ni", rotations["T8"], d)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def coman_directions(robot, joints, start, end):
    model, data = robot.model, robot.create_data()
    torso = model.getFrameId("DWYTorso")
    a, b = model.getFrameId(start), model.getFrameId(end)
    out = []
    for q in joints:
        pin.framesForwardKinematics(model, data, robot.q_from_joints(joints=q))
        d = data.oMf[torso].rotation.T @ (data.oMf[b].translation - data.oMf[a].translation)
        out.append(d / np.linalg.norm(d))
    return np.array(out)


def angle_deg(u, v):
    return np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", u, v), -1.0, 1.0)))


def test_real_mvnx_retargets_within_limits(recording, retargeted, robot):
    time_s, _, _ = recording
    _, joints, _ = retargeted
    assert joints.shape == (112, 23) and np.isfinite(joints).all()
    assert np.all(joints >= robot.lower - 1e-12) and np.all(joints <= robot.upper + 1e-12)
    speed = np.abs(np.diff(joints, axis=0)) / np.diff(time_s)[:, None]
    assert speed.max() <= 4.0 + 1e-9


@pytest.mark.parametrize("bone", sorted(BONES))
def test_map_conventions_match_the_recordings_segment_positions(recording, retargeted, robot, bone):
    """The exact map (limits aside) puts every arm bone where the recording has it."""
    exact, _, _ = retargeted
    (h_start, h_end), (c_start, c_end) = BONES[bone]
    error = angle_deg(human_directions(recording, h_start, h_end), coman_directions(robot, exact, c_start, c_end))
    # the acceptance asks for 20°; the map turns COMAN's own bones (which lean 4-5° off its link
    # axes) onto the segments, so with the limits aside it is exact
    assert np.median(error) < 0.5


@pytest.mark.parametrize("bone", sorted(BONES))
def test_retargeted_arms_match_where_coman_can_reach(recording, retargeted, robot, bone):
    """Within limits: the right arm is reachable in every frame; the left hand rests on the chest,
    which needs more humeral twist than COMAN's ±90° ShYaw, and the refit trades the two bones."""
    _, joints, report = retargeted
    (h_start, h_end), (c_start, c_end) = BONES[bone]
    error = angle_deg(human_directions(recording, h_start, h_end), coman_directions(robot, joints, c_start, c_end))
    side = bone.split()[0]
    columns = [robot.joint_names.index(j) for j in ARM_JOINTS[side]]
    unclamped = ~report.position_clamped[:, columns].any(axis=1)
    if side == "right":
        assert unclamped.all()
        assert np.median(error) < 20.0
    else:
        assert not unclamped.any()
        assert report.max_violation[robot.joint_names.index("LShYaw")] > 0.2
        assert np.median(error) < 40.0
