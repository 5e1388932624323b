"""The synthetic demonstrator's skeleton and the documented MVNX joint-angle convention."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from mcplan.synth.mvnx import joint_angles_deg
from mcplan.synth.skeleton import JOINTS, SEGMENTS, build_skeleton


def identity_positions(sk):
    data = sk.model.createData()
    pin.framesForwardKinematics(sk.model, data, sk.neutral())
    return {s: data.oMf[sk.frame_id[s]].translation.copy() for s in SEGMENTS}


def test_xsens_skeleton_has_23_segments_and_22_ball_joints():
    sk = build_skeleton(1.75)
    assert len(SEGMENTS) == 23 and len(JOINTS) == 22
    assert JOINTS[:6] == ["jL5S1", "jL4L3", "jL1T12", "jT9T8", "jT1C7", "jC1Head"]
    assert sk.model.nq == 7 + 22 * 3 and sk.model.nv == 6 + 22 * 3
    assert sk.body_mass == pytest.approx(23.0 * 1.75 ** 2)
    data = sk.model.createData()
    assert pin.computeTotalMass(sk.model, data) == pytest.approx(sk.body_mass, rel=1e-3)


@pytest.mark.parametrize("height", [1.60, 1.75, 1.90])
def test_identity_pose_follows_winter_proportions(height):
    p = identity_positions(build_skeleton(height))
    assert p["Pelvis"][2] == pytest.approx(0.530 * height)                       # hip joint
    assert p["RightLowerLeg"][2] == pytest.approx(0.285 * height)                # knee
    assert p["RightFoot"][2] == pytest.approx(0.039 * height)                    # ankle
    upper_arm = np.linalg.norm(p["RightForeArm"] - p["RightUpperArm"])
    assert upper_arm == pytest.approx(0.186 * height)
    # arms straight out to the sides at shoulder height, every frame aligned with the world
    assert p["LeftHand"][1] - p["LeftUpperArm"][1] == pytest.approx((0.186 + 0.146) * height)
    assert p["LeftHand"][2] == pytest.approx(p["LeftUpperArm"][2])


def test_joint_angle_convention_is_zxy_on_isb_axes():
    R = np.tile(np.eye(3), (1, 23, 1, 1))
    knee = SEGMENTS.index("RightLowerLeg")
    elbow = SEGMENTS.index("LeftForeArm")
    # the lower leg turned 30 deg about the Xsens +Y (left) axis: the knee flexes,
    # which is -30 deg about the ISB z axis (pointing right): the third angle
    R[0, knee:knee + 3] = Rotation.from_euler("y", 30, degrees=True).as_matrix()
    # the left forearm turned 20 deg about Xsens +X (forward) = ISB x: the first angle
    R[0, elbow:elbow + 2] = Rotation.from_euler("x", 20, degrees=True).as_matrix()
    angles = joint_angles_deg(R)
    np.testing.assert_allclose(angles[0, JOINTS.index("jRightKnee")], [0, 0, -30], atol=1e-9)
    np.testing.assert_allclose(angles[0, JOINTS.index("jRightAnkle")], [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(angles[0, JOINTS.index("jLeftElbow")], [20, 0, 0], atol=1e-9)
    # a rotation about Xsens Z (up) = ISB y: the second angle
    R2 = np.tile(np.eye(3), (1, 23, 1, 1))
    R2[0, SEGMENTS.index("Head")] = Rotation.from_euler("z", 15, degrees=True).as_matrix()
    np.testing.assert_allclose(joint_angles_deg(R2)[0, JOINTS.index("jC1Head")], [0, 15, 0], atol=1e-9)


def test_contact_points_lie_on_the_skin_model():
    sk = build_skeleton(1.75)
    for link, (segment, point) in sk.contact_points.items():
        spheres = [sp for sp in sk.spheres if sp.segment == segment]
        depth = min(np.linalg.norm(point - sp.center) - sp.radius for sp in spheres)
        assert -0.001 <= depth <= 0.02, link   # on (or just off) the body, never inside it
