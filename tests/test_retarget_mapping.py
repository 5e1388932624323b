"""The Xsens -> COMAN joint map, chain by chain, on poses built by hand.

Poses are written as Xsens segment rotations in the world: in Xsens's
identity pose every segment frame is the world's (x forward, y left, z up,
arms out to the sides, palms down).  ``ARMS_DOWN`` lowers both arms to the
sides, which is COMAN's zero.  The COMAN axes and limits below are the URDF's
numbers; a last test checks that the project's model has them.
"""

import numpy as np
import pytest

from stages.retarget import rotations as rot
from stages.retarget.mapping import JointAxis, XsensToComan, load_map

X, Y, Z = np.eye(3)
WAIST_LAT_AXIS = np.array([0.93969262078, 0.0, 0.34202014332])
COMAN = {  # name: (axis, lower, upper) from the COMAN URDF
    "WaistLat": (WAIST_LAT_AXIS, -0.5236, 0.5235), "WaistSag": (Y, -0.3491, 0.8727),
    "WaistYaw": (Z, -1.3963, 1.3962),
    "RShSag": (Y, -3.4034, 1.6581), "RShLat": (X, -2.094, 0.31415), "RShYaw": (Z, -1.5708, 1.5708),
    "RElbj": (Y, -2.3562, 0.0),
    "LShSag": (Y, -3.4034, 1.6581), "LShLat": (X, -0.31415, 2.094), "LShYaw": (Z, -1.5708, 1.5708),
    "LElbj": (Y, -2.3562, 0.0),
    "RHipSag": (Y, -1.9199, 0.7854), "RHipLat": (X, -1.0472, 0.4363), "RHipYaw": (Z, -0.8727, 0.8727),
    "RKneeSag": (Y, -0.1745, 1.9199), "RAnkLat": (X, -0.6109, 0.6109), "RAnkSag": (Y, -1.2217, 1.2217),
    "LHipSag": (Y, -1.9199, 0.7854), "LHipLat": (X, -0.4363, 1.0472), "LHipYaw": (Z, -0.8727, 0.8727),
    "LKneeSag": (Y, -0.1745, 1.9199), "LAnkLat": (X, -0.6109, 0.6109), "LAnkSag": (Y, -1.2217, 1.2217),
}
PARAMS = {"twist_from_hinge_deg": [10.0, 25.0], "limb_fit_weights": [1.0, 1.0], "limb_fit_iterations": 12, "limb_fit_tolerance_deg": 2.0, "limb_bone_passes": 1}


def Rx(deg):
    return rot.axis_angle(X, [np.radians(deg)])


def Ry(deg):
    return rot.axis_angle(Y, [np.radians(deg)])


def Rz(deg):
    return rot.axis_angle(Z, [np.radians(deg)])


ARMS_DOWN = {"RightUpperArm": Rx(90), "RightForeArm": Rx(90), "LeftUpperArm": Rx(-90), "LeftForeArm": Rx(-90)}


@pytest.fixture(scope="module")
def joint_map():
    axes = {n: JointAxis(n, a / np.linalg.norm(a), lo, hi) for n, (a, lo, hi) in COMAN.items()}
    return XsensToComan.from_axes(axes, list(COMAN), PARAMS)


def angles(joint_map, **segments) -> dict:
    """COMAN angles (deg) of one pose; segments not given keep the arms-down pose (or identity)."""
    pose = {s: np.eye(3)[None] for s in joint_map.segments}
    pose.update({k: v for k, v in ARMS_DOWN.items()})
    pose.update(segments)
    q = joint_map.map(pose)[0]
    return dict(zip(joint_map.joint_names, np.degrees(q)))


def assert_only(result: dict, expected: dict, tol=1e-6):
    for name, value in result.items():
        assert value == pytest.approx(expected.get(name, 0.0), abs=tol), name


# ---------------------------------------------------------------------- zero poses
def test_arms_down_is_coman_zero(joint_map):
    assert_only(angles(joint_map), {})


def test_xsens_identity_pose_has_the_arms_out(joint_map):
    result = angles(joint_map, RightUpperArm=np.eye(3)[None], RightForeArm=np.eye(3)[None],
                    LeftUpperArm=np.eye(3)[None], LeftForeArm=np.eye(3)[None])
    assert_only(result, {"RShLat": -90.0, "LShLat": 90.0})


# ---------------------------------------------------------------------- arms
def test_shoulder_flexion_forward_is_negative_sag(joint_map):
    forward = Ry(-60) @ Rx(90)          # arm raised 60° forward from hanging
    assert_only(angles(joint_map, RightUpperArm=forward, RightForeArm=forward), {"RShSag": -60.0})
    left = Ry(-60) @ Rx(-90)
    assert_only(angles(joint_map, LeftUpperArm=left, LeftForeArm=left), {"LShSag": -60.0})


def test_shoulder_abduction_is_outward_lat(joint_map):
    right = Rx(-30) @ Rx(90)            # right arm 30° out to the right
    assert_only(angles(joint_map, RightUpperArm=right, RightForeArm=right), {"RShLat": -30.0})
    left = Rx(30) @ Rx(-90)
    assert_only(angles(joint_map, LeftUpperArm=left, LeftForeArm=left), {"LShLat": 30.0})


def test_elbow_flexion_is_negative_elbj(joint_map):
    # the elbow flexes about the upper arm segment's z (palms-down identity): right +z, left -z
    assert_only(angles(joint_map, RightForeArm=Rx(90) @ Rz(70)), {"RElbj": -70.0})
    assert_only(angles(joint_map, LeftForeArm=Rx(-90) @ Rz(-70)), {"LElbj": -70.0})


def test_humeral_rotation_with_bent_elbow_is_shoulder_yaw(joint_map):
    # internal rotation of the hanging right arm (about world z) turns the bent forearm towards the body
    result = angles(joint_map, RightUpperArm=Rz(30) @ Rx(90), RightForeArm=Rz(30) @ Rx(90) @ Rz(90))
    assert_only(result, {"RShYaw": 30.0, "RElbj": -90.0})
    result = angles(joint_map, LeftUpperArm=Rz(-30) @ Rx(-90), LeftForeArm=Rz(-30) @ Rx(-90) @ Rz(-90))
    assert_only(result, {"LShYaw": -30.0, "LElbj": -90.0})


def test_humeral_rotation_with_straight_elbow_comes_from_the_rotation(joint_map):
    result = angles(joint_map, RightUpperArm=Rz(25) @ Rx(90), RightForeArm=Rz(25) @ Rx(90))
    assert_only(result, {"RShYaw": 25.0})


def test_clavicle_is_composed_into_the_shoulder(joint_map):
    # a shrug of the shoulder segment alone changes nothing: only T8 -> upper arm counts
    assert_only(angles(joint_map, RightShoulder=Rx(-20)), {})


def test_arm_keeps_its_world_direction_when_the_trunk_bends(joint_map):
    result = angles(joint_map, T8=Ry(20))
    assert_only(result, {"WaistSag": 20.0, "RShSag": -20.0, "LShSag": -20.0})


def test_forearm_out_of_the_elbow_plane_is_reached_by_shoulder_yaw(joint_map):
    # a carrying-angle-like elbow (flexion about a tilted axis) still gives the forearm's direction
    axis = np.array([0.3, 0.0, 1.0])
    forearm = Rx(90) @ rot.axis_angle(axis, [np.radians(80)])
    result = angles(joint_map, RightForeArm=forearm)
    forearm_dir = (forearm[0] @ np.array([0.0, -1.0, 0.0]))           # right forearm bone = -y
    q = np.radians([result["RShSag"], result["RShLat"], result["RShYaw"], result["RElbj"]])
    coman_dir = (rot.axis_angle(Y, [q[0]])[0] @ rot.axis_angle(X, [q[1]])[0] @ rot.axis_angle(Z, [q[2]])[0]
                 @ rot.axis_angle(Y, [q[3]])[0] @ np.array([0.0, 0.0, -1.0]))
    assert np.degrees(np.arccos(np.clip(coman_dir @ forearm_dir, -1, 1))) < 0.01


# ---------------------------------------------------------------------- waist
def test_spine_is_composed_into_the_waist(joint_map):
    # 5° flexion at each of the four spine joints: only Pelvis -> T8 counts
    result = angles(joint_map, L5=Ry(5), L3=Ry(10), T12=Ry(15), T8=Ry(20), RightUpperArm=Ry(20) @ Rx(90),
                    RightForeArm=Ry(20) @ Rx(90), LeftUpperArm=Ry(20) @ Rx(-90), LeftForeArm=Ry(20) @ Rx(-90))
    assert_only(result, {"WaistSag": 20.0})


def test_trunk_twist_is_waist_yaw(joint_map):
    arms = {k: Rz(30) @ v for k, v in ARMS_DOWN.items()}
    assert_only(angles(joint_map, T8=Rz(30), **arms), {"WaistYaw": 30.0})


def test_rotation_about_the_tilted_axis_is_pure_waist_lat(joint_map):
    bend = rot.axis_angle(WAIST_LAT_AXIS, [np.radians(15)])
    arms = {k: bend @ v for k, v in ARMS_DOWN.items()}
    assert_only(angles(joint_map, T8=bend, **arms), {"WaistLat": 15.0})


def test_lateral_bend_about_world_x_needs_all_three_waist_joints(joint_map):
    bend = Rx(10)                                         # trunk tilted 10° to the right
    arms = {k: bend @ v for k, v in ARMS_DOWN.items()}
    result = angles(joint_map, T8=bend, **arms)
    assert result["WaistLat"] > 9.0                       # the tilted axis does most of it ...
    assert abs(result["WaistYaw"]) > 2.0                  # ... and its z part is undone by the yaw
    q = np.radians([result["WaistLat"], result["WaistSag"], result["WaistYaw"]])
    rebuilt = (rot.axis_angle(WAIST_LAT_AXIS, [q[0]])[0] @ rot.axis_angle(Y, [q[1]])[0]
               @ rot.axis_angle(Z, [q[2]])[0])
    np.testing.assert_allclose(rebuilt, bend[0], atol=1e-9)


# ---------------------------------------------------------------------- legs
def test_hip_flexion_and_knee_flexion(joint_map):
    result = angles(joint_map, RightUpperLeg=Ry(-45), RightLowerLeg=Ry(15), RightFoot=Ry(15))
    assert_only(result, {"RHipSag": -45.0, "RKneeSag": 60.0})


def test_hip_abduction_is_outward_lat(joint_map):
    right = Rx(-20)
    assert_only(angles(joint_map, RightUpperLeg=right, RightLowerLeg=right, RightFoot=right), {"RHipLat": -20.0})
    left = Rx(20)
    assert_only(angles(joint_map, LeftUpperLeg=left, LeftLowerLeg=left, LeftFoot=left), {"LHipLat": 20.0})


def test_hip_rotation_with_bent_knee_is_hip_yaw(joint_map):
    shin = Rz(20) @ Ry(60)
    result = angles(joint_map, LeftUpperLeg=Rz(20), LeftLowerLeg=shin, LeftFoot=shin)
    assert_only(result, {"LHipYaw": 20.0, "LKneeSag": 60.0})


def test_ankle_flexion_and_inversion(joint_map):
    assert_only(angles(joint_map, RightFoot=Ry(-20)), {"RAnkSag": -20.0})   # toes up
    assert_only(angles(joint_map, LeftFoot=Rx(15)), {"LAnkLat": 15.0})
    # the foot's twist about the shin has no COMAN joint and is dropped
    assert_only(angles(joint_map, LeftFoot=Rz(25)), {})


# ---------------------------------------------------------------------- the map file and the model
def test_map_file_lists_every_joint_with_a_rationale():
    spec = load_map()
    assert sorted(spec["joints"]) == sorted(COMAN)
    assert all(len(j["why"]) > 20 and j["sign"] in (1, -1) for j in spec["joints"].values())
    assert spec["chains"]["waist"]["xsens_joints"] == ["jL5S1", "jL4L3", "jL1T12", "jT9T8"]
    dropped = set(spec["dropped"]["segments"])
    assert {"Neck", "Head", "RightHand", "LeftHand", "RightToe", "LeftToe"} <= dropped


def test_the_project_model_has_these_axes_and_limits():
    import models
    from stages.retarget.mapping import joint_axes_from_model
    axes = joint_axes_from_model(models.load_robot())
    for name, (axis, lower, upper) in COMAN.items():
        np.testing.assert_allclose(axes[name].axis, axis / np.linalg.norm(axis), atol=1e-9, err_msg=name)
        assert (axes[name].lower, axes[name].upper) == pytest.approx((lower, upper), abs=1e-6), name


def test_a_limb_beyond_its_limits_is_refitted_closer_than_a_clamp(joint_map):
    # left hand on the chest: elbow bent 100°, humerus twisted 130° inwards (COMAN's ShYaw stops at 90°)
    upper = Rz(-130) @ Rx(-90)
    forearm = upper @ Rz(-100)
    pose = {s: np.eye(3)[None] for s in joint_map.segments}
    pose.update(ARMS_DOWN)
    pose.update(LeftUpperArm=upper, LeftForeArm=forearm)
    exact, within = joint_map.map_within_limits(pose)
    names = ["LShSag", "LShLat", "LShYaw", "LElbj"]
    cols = [joint_map.joint_names.index(n) for n in names]
    assert np.degrees(exact[0, cols[2]]) == pytest.approx(-130.0)
    lower, upper_lim = joint_map.lower[cols], joint_map.upper[cols]
    assert np.all(within[0, cols] >= lower) and np.all(within[0, cols] <= upper_lim)

    def bone_errors(q):
        """Angles (deg) between COMAN's and the human's upper arm and forearm."""
        r = rot.axis_angle(Y, [q[0]])[0] @ rot.axis_angle(X, [q[1]])[0] @ rot.axis_angle(Z, [q[2]])[0]
        coman = (r @ [0.0, 0.0, -1.0], r @ rot.axis_angle(Y, [q[3]])[0] @ [0.0, 0.0, -1.0])
        human = (upper[0] @ [0.0, 1.0, 0.0], forearm[0] @ [0.0, 1.0, 0.0])    # left arm bones = +y
        return np.array([np.degrees(np.arccos(np.clip(c @ h, -1, 1))) for c, h in zip(coman, human)])

    def chord_cost(errors_deg):   # the refit's objective with unit weights: sum of |d_coman - d_human|^2
        return float(np.sum((2 * np.sin(np.radians(errors_deg) / 2)) ** 2))

    clamped = bone_errors(np.clip(exact[0, cols], lower, upper_lim))
    refitted = bone_errors(within[0, cols])
    assert clamped[0] == pytest.approx(0.0, abs=1e-6) and clamped[1] > 35.0   # clamping keeps the arm, loses the hand
    assert refitted[1] < clamped[1] - 3.0                                      # the refit trades some arm for hand
    assert chord_cost(refitted) < chord_cost(clamped) - 0.02


def test_with_comans_bones_a_straight_hanging_arm_hangs_straight():
    """COMAN's elbow sits 15 mm in front of the upper arm's twist axis and the wrist 15 mm behind
    the elbow: the map bends COMAN's elbow by 8.7° so that both of its bones hang vertically."""
    import models
    robot = models.load_robot()
    joint_map = XsensToComan.from_robot(robot, PARAMS)
    pose = {s: np.eye(3)[None] for s in joint_map.segments}
    pose.update(ARMS_DOWN)
    q = joint_map.map(pose)[0]
    elbow = q[joint_map.joint_names.index("RElbj")]
    assert np.degrees(elbow) == pytest.approx(-8.66, abs=0.05)
    data = robot.forward(robot.q_from_joints(joints=q))
    for a, b in (("RShr", "RElb"), ("RElb", "r_wrist"), ("LShr", "LElb"), ("LElb", "l_wrist")):
        d = robot.frame_position(data, b) - robot.frame_position(data, a)
        assert np.degrees(np.arccos(-d[2] / np.linalg.norm(d))) < 0.01, (a, b)
