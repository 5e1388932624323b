"""COMAN in Pinocchio and FCL: structure, contact description, postures, contact frames on the surface."""

import numpy as np
import pinocchio as pin
import pytest


MM = 1e-3


# ------------------------------------------------------------------ geometry helpers

def segment(shape, pose):
    rot, p = pose
    half = 0.5 * shape.length * rot[:, 2]
    return p + half, p - half


def lowest_z(shape, pose) -> float:
    """World height of the shape's lowest point."""
    rot, p = pose
    if shape.kind == "capsule":
        return min(e[2] for e in segment(shape, pose)) - shape.radius
    return p[2] - np.abs(rot[2, :]) @ (np.array(shape.size) / 2)


def signed_distance_to_surface(shape, pose, x) -> float:
    rot, p = pose
    if shape.kind == "capsule":
        a, b = segment(shape, pose)
        t = np.clip((x - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        return np.linalg.norm(x - (a + t * (b - a))) - shape.radius
    excess = np.abs(rot.T @ (x - p)) - np.array(shape.size) / 2
    return np.linalg.norm(np.maximum(excess, 0.0)) + min(excess.max(), 0.0)


def turn_frame_up(robot, q, frame):
    """Rotate the whole robot about its base so that ``frame``'s z axis points up (world +z)."""
    data = robot.forward(q)
    z = data.oMf[robot.frame_id(frame)].rotation[:, 2]
    axis = np.cross(z, [0.0, 0.0, 1.0])
    turn = pin.exp3(axis / np.linalg.norm(axis) * np.arctan2(np.linalg.norm(axis), z[2])) \
        if np.linalg.norm(axis) > 1e-12 else np.eye(3)
    q = q.copy()
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(turn, np.zeros(3)) * pin.XYZQUATToSE3(q[:7]))
    return q


# ------------------------------------------------------------------ structure

def test_dimensions_and_mass(robot):
    assert (robot.model.nq, robot.model.nv) == (30, 29)
    assert len(robot.joint_names) == 23
    assert robot.model.names[1] == "root_joint"
    assert robot.mass == pytest.approx(28.893, abs=0.001)


def test_limits_and_indices(robot):
    assert np.all(robot.velocity_limit == 4.0)
    assert np.all(robot.effort_limit == 50.0)
    assert np.all(robot.lower < robot.upper)
    # the knee bends forward only, the elbow backward only (reference convention)
    knee, elbow = robot.joint_names.index("LKneeSag"), robot.joint_names.index("RElbj")
    assert (robot.lower[knee], robot.upper[knee]) == (-0.1745, 1.9199)
    assert (robot.lower[elbow], robot.upper[elbow]) == (-2.3562, 0.0)
    assert sorted(robot.q_index.values()) == list(range(7, 30))
    assert sorted(robot.v_index.values()) == list(range(6, 29))


def test_q_round_trip_and_quaternion_order(robot):
    rng = np.random.default_rng(3)
    joints = rng.uniform(robot.lower, robot.upper)
    quat_wxyz = np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])  # 0.6 rad about z
    q = robot.q_from_joints((0.1, -0.2, 0.5), quat_wxyz, joints)
    assert np.allclose(robot.joint_array(q), joints)
    assert np.allclose(list(robot.joints_from_q(q).values()), joints)
    pos, quat = robot.base_from_q(q)
    assert np.allclose(pos, (0.1, -0.2, 0.5)) and np.allclose(quat, quat_wxyz)
    data = robot.forward(q)
    assert np.allclose(pin.log3(data.oMi[1].rotation), [0.0, 0.0, 0.6])
    with pytest.raises(KeyError):
        robot.q_from_joints(joints={"NoSuchJoint": 0.0})


def test_shapes(robot):
    capsules = [s for s in robot.shapes if s.kind == "capsule"]
    boxes = [s for s in robot.shapes if s.kind == "box"]
    assert len(capsules) == 24 and {b.name for b in boxes} == {"LFoot", "RFoot"}
    assert all(b.size == (0.2, 0.1, 0.04) for b in boxes)
    # the forearm capsule rides on the elbow joint (its link is fixed to LElb)
    assert robot.model.names[robot.shape("LForearm").parent_joint] == "LElbj"
    # left and right capsules are mirror images in y (Leg4's two variants were fitted separately)
    for left in capsules:
        if left.name.startswith("L"):
            right = robot.shape("R" + left.name[1:])
            assert right.radius == pytest.approx(left.radius, abs=0.1 * MM)
            mirrored = right.placement.translation * [1, -1, 1]
            if left.name.endswith(("Elb", "Forearm")):  # one elbow and one forearm fit serve both sides
                mirrored = right.placement.translation
            assert left.placement.translation == pytest.approx(mirrored, abs=0.5 * MM), left.name


# ------------------------------------------------------------------ contact description

def test_contact_links(robot):
    links = robot.contact_links
    assert set(links) == {"LFoot", "RFoot", "LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee"}
    assert {n: c.frame for n, c in links.items()}["LKnee"] == "l_knee"
    assert robot.chains["left_arm"] == ["shoulder", "elbow", "hand"]
    assert robot.chains["right_leg"] == ["hip", "knee", "foot"]
    assert links["LElbow"].precedence < links["LHand"].precedence
    assert links["RKnee"].precedence < links["RFoot"].precedence
    assert (links["LElbow"].weight, links["LHand"].weight, links["LKnee"].weight, links["LFoot"].weight) \
        == (1.0, 0.1, 1.0, 1.0)
    assert links["LHand"].shape == "LForearm" and links["RElbow"].shape == "RElb"
    assert ("LElbow", "RElbow") in robot.symmetric_pairs and len(robot.symmetric_pairs) == 4


def test_self_collision_pairs_cover_the_thesis_set(robot):
    pairs = {frozenset(p) for p in robot.self_collision_pairs}
    assert len(pairs) == len(robot.self_collision_pairs) == 240
    required = [("LElb", "RElb"), ("LForearm", "RForearm"), ("LShy", "RShy"), ("LFoot", "RFoot"),
                ("LLowLeg", "RLowLeg"), ("LThighLowLeg", "RThighLowLeg"),
                ("LElb", "LLowLeg"), ("LElb", "RLowLeg"), ("RElb", "LLowLeg"), ("RElb", "RLowLeg")]
    assert all(frozenset(p) in pairs for p in required)
    excluded = {frozenset(e["pair"]) for e in robot.excluded_pairs}
    assert not pairs & excluded


def test_self_collision_pairs_are_every_far_pair_clear_at_zero(robot):
    """325 shape pairs; 245 more than three joints apart; 5 of those overlap or nearly touch at q = 0."""
    names = [s.name for s in robot.shapes]
    every = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    far = [p for p in every if robot.joints_apart(*p) > 3]
    assert (len(every), len(far)) == (325, 245)
    assert {frozenset(p) for p in robot.self_collision_pairs} | {frozenset(e["pair"]) for e in robot.excluded_pairs} \
        == {frozenset(p) for p in far}
    # the cases are now checked: shin against upper arm, thigh against the waist links
    checked = {frozenset(p) for p in robot.self_collision_pairs}
    assert {frozenset(p) for p in [("RLowLeg", "RShy"), ("LLowLeg", "LShy"), ("DWS", "LThighUpLeg"),
                                   ("DWL", "LThighLowLeg")]} <= checked


def test_joints_apart_counts_moving_joints_on_the_tree_path(robot):
    assert robot.joints_apart("LElb", "LForearm") == 0      # a fixed link is part of its elbow body
    assert robot.joints_apart("LShy", "LForearm") == 1
    assert robot.joints_apart("Waist", "LThighUpLeg") == 2  # hip pitch, hip roll
    assert robot.joints_apart("DWL", "LThighUpLeg") == 3
    assert robot.joints_apart("DWYTorso", "LElb") == 4
    assert robot.joints_apart("RShy", "RLowLeg") == 10


CLEARANCE = 15 * MM  # checked pairs start further apart than the planner's safety distance (10 mm)


def test_checked_pairs_are_clear_at_zero_and_home(robot):
    for q in (robot.q_from_joints((0, 0, 1)), robot.home_q()):
        distances = robot.pair_distances(robot.forward(q))
        closest = min(distances, key=lambda d: d.distance)
        assert closest.distance > CLEARANCE, closest


def test_excluded_pairs_are_too_close_at_zero(robot):
    data = robot.forward(robot.q_from_joints((0, 0, 1)))
    pairs = [tuple(e["pair"]) for e in robot.excluded_pairs]
    for entry, d in zip(robot.excluded_pairs, robot.pair_distances(data, pairs)):
        assert d.distance == pytest.approx(entry["distance_at_zero_mm"] * MM, abs=2 * MM), entry
        assert d.distance < CLEARANCE


def test_fcl_nearest_points_are_consistent(robot):
    """FCL's nearest points come back in world coordinates and lie on the two surfaces."""
    data = robot.forward(robot.home_q())
    poses = robot.shape_poses(data)
    for d in robot.pair_distances(data)[:10]:
        assert np.linalg.norm(d.point_a - d.point_b) == pytest.approx(d.distance, abs=1e-6)
        for name, point in ((d.shape_a, d.point_a), (d.shape_b, d.point_b)):
            assert signed_distance_to_surface(robot.shape(name), poses[name], point) == pytest.approx(0, abs=1e-6)


# ------------------------------------------------------------------ postures

def test_home_stands_flat_with_bent_knees(robot):
    q = robot.home_q(x=-0.3, y=0.1)
    data = robot.forward(q)
    for sole in ("l_sole", "r_sole"):
        placement = data.oMf[robot.frame_id(sole)]
        assert placement.translation[2] == pytest.approx(0.0, abs=1e-9)
        assert placement.rotation[:, 2] @ [0, 0, 1] == pytest.approx(1.0, abs=1e-9)  # flat
    assert robot.joints_from_q(q)["LKneeSag"] == pytest.approx(0.5)
    assert data.oMi[1].translation[:2] == pytest.approx([-0.3, 0.1])
    # pelvis about 0.5 m up (knees bent: a little below the straight-leg height)
    assert 0.45 < q[2] < robot.forward(robot.q_from_joints()).oMi[1].translation[2] - robot.forward(
        robot.q_from_joints()).oMf[robot.frame_id("l_sole")].translation[2]
    # the centre of mass is above the support polygon of the two feet
    com = pin.centerOfMass(robot.model, robot.create_data(), q)
    toe = data.oMf[robot.frame_id("l_sole")].translation[0] + 0.13
    heel = data.oMf[robot.frame_id("l_sole")].translation[0] - 0.07
    assert heel + 0.02 < com[0] < toe - 0.02


# ------------------------------------------------------------------ contact frames on the surface

CANONICAL = {
    # contact link: joints (others 0); the robot is then turned so the frame's z points up
    "LFoot": "home", "RFoot": "home",
    "LElbow": {"LElbj": -np.pi / 2}, "RElbow": {"RElbj": -np.pi / 2},  # forearm flat on a table
    "LHand": {"LElbj": -np.pi / 2}, "RHand": {"RElbj": -np.pi / 2},  # forearm sloping to the table
    "LKnee": {"LKneeSag": np.pi / 2, "LAnkSag": 1.2217},  # shin flat on a table, foot pointing back
    "RKnee": {"RKneeSag": np.pi / 2, "RAnkSag": 1.2217},
}
LEG_PARTS = ("HipMot", "ThighUpLeg", "ThighLowLeg", "LowLeg", "Footmot", "Foot")


def canonical_q(robot, link):
    joints = CANONICAL[link]
    if joints == "home":
        return robot.home_q()
    return turn_frame_up(robot, robot.q_from_joints((0, 0, 1), (1, 0, 0, 0), joints),
                         robot.contact_links[link].frame)


def shapes_near(robot, link):
    """The shapes that must stay above the contact plane: all for a sole on the (infinite) floor,
    the touching limb for a table contact (the rest of the body hangs beside the table)."""
    if link.endswith("Foot"):
        return robot.shapes
    leg = link.endswith("Knee")
    return [s for s in robot.shapes if s.name[0] == link[0] and s.name[1:].startswith(LEG_PARTS) == leg]


@pytest.mark.parametrize("link", sorted(CANONICAL))
def test_contact_frame_on_touching_surface(robot, link):
    contact = robot.contact_links[link]
    data = robot.forward(canonical_q(robot, link))
    poses = robot.shape_poses(data)
    frame = data.oMf[contact.frame_id]
    assert frame.rotation[:, 2] @ [0, 0, 1] == pytest.approx(1.0, abs=1e-9)
    point = frame.translation
    touching = robot.shape(contact.shape)
    assert abs(signed_distance_to_surface(touching, poses[touching.name], point)) <= 1 * MM
    for shape in shapes_near(robot, link):
        assert lowest_z(shape, poses[shape.name]) >= point[2] - 1 * MM, shape.name
    # the touching shape reaches the plane exactly at the frame: it is its lowest point
    assert lowest_z(touching, poses[touching.name]) == pytest.approx(point[2], abs=1 * MM)


def test_flat_forearm_touches_at_the_elbow_not_the_forearm(robot):
    """The elbow capsule protrudes below the forearm capsule by about 8 mm."""
    data = robot.forward(canonical_q(robot, "LElbow"))
    poses = robot.shape_poses(data)
    gap = lowest_z(robot.shape("LForearm"), poses["LForearm"]) - lowest_z(robot.shape("LElb"), poses["LElb"])
    assert gap == pytest.approx(8 * MM, abs=1 * MM)
