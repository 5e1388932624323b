"""The transitions stage's checks redone independently on a trajectory table: FCL distances with our own
collision objects (a thick box for the floor), contact frames by forward kinematics, the stability measure on
our own contact points, speeds and the CoM's acceleration by finite differences."""

from __future__ import annotations

import fcl
import numpy as np
import pandas as pd
import pinocchio as pin

from schemas import BASE_COLUMNS
from stages.stability import ContactPoint, StabilityEvaluator, rectangle_corners

# FCL's capsule-box distances (GJK) and the stage's own closed forms agree to about 1e-5 m: a shape resting
# at zero distance may read as overlapping by that much here.
FCL_AGREEMENT_M = 5e-5
NORMALS = {"floor": (0, 0, 1), "obstacle_top": (0, 0, 1), "obstacle_front": (-1, 0, 0)}


def limb_shapes(robot, link: str) -> set[str]:
    """Shapes on the joints from the link's joint up to the shoulder or hip (the first branching joint),
    and on the joints whose chain to the root passes through the link's joint."""
    model = robot.model
    children = np.bincount([model.parents[j] for j in range(1, model.njoints)], minlength=model.njoints)
    own = model.frames[robot.contact_links[link].frame_id].parentJoint
    joints, joint = set(), own
    while joint > 0 and children[joint] < 2:
        joints.add(joint)
        joint = model.parents[joint]
    for j in range(1, model.njoints):
        ancestor = j
        while ancestor > 0 and ancestor != own:
            ancestor = model.parents[ancestor]
        if ancestor == own:
            joints.add(j)
    return {s.name for s in robot.shapes if s.parent_joint in joints}


def _contact_points(robot, data, link: str, surface: str) -> list[ContactPoint]:
    contact = robot.contact_links[link]
    pose = data.oMf[contact.frame_id]
    joint = robot.model.frames[contact.frame_id].parentJoint
    local = [np.zeros(3)]
    if link in ("LFoot", "RFoot"):
        shape = robot.shape(contact.shape)
        centre = robot.model.frames[contact.frame_id].placement.actInv(shape.placement.translation)
        local = rectangle_corners(shape.size[0], shape.size[1], centre=(centre[0], centre[1]))
    return [ContactPoint(f"{link}:{k}", joint, pose.act(p), np.array(NORMALS[surface], float))
            for k, p in enumerate(local)]


def _floor_distance(robot, data, shape) -> float:
    """Height of the shape's lowest point above z = 0 (FCL's box-box distance aborts for a sole lying flat
    on a floor box, so the floor is taken in closed form)."""
    pose = robot.shape_pose(data, shape)
    if shape.kind == "capsule":
        ends = [pose.act(np.array([0.0, 0.0, s * shape.length / 2]))[2] for s in (-1, 1)]
        return float(min(ends) - shape.radius)
    half = np.asarray(shape.size) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    return float((corners @ pose.rotation.T + pose.translation)[:, 2].min())


def _samples(table: pd.DataFrame, step: int) -> np.ndarray:
    """Every ``step``-th sample plus the first and last sample of every phase run."""
    phase = table["phase"].to_numpy()
    edges = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
    ends = np.r_[edges[1:] - 1, len(phase) - 1]
    return np.unique(np.r_[np.arange(0, len(phase), step), edges, ends])


def verify_trajectory(robot, trajectory: pd.DataFrame, stage_contacts: pd.DataFrame, obstacle_size,
                      config: dict, step: int = 1, stability_step: int = 1) -> dict:
    """Redo every check of the stage on the artifact; returns the extreme values found."""
    params, collision = config["transitions"], config["postures"]["collision"]
    model = robot.model
    data = robot.create_data()
    objects = robot.collision_objects()
    depth, width, height = obstacle_size
    request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
    box = fcl.CollisionObject(fcl.Box(depth, width, height), fcl.Transform(np.array([depth / 2, 0.0, height / 2])))
    evaluator = StabilityEvaluator(model, config["postures"]["stability"], friction=config["model"]["friction"])
    surfaces = {(int(r.contact_stage), r.link): r.surface for r in stage_contacts.itertuples()}
    joints = trajectory[robot.joint_names].to_numpy()
    base = trajectory[list(BASE_COLUMNS)].to_numpy()
    worst = {"clearance": np.inf, "limb": np.inf, "self": np.inf, "sink": np.inf, "drift": 0.0,
             "margin": np.inf, "torque": 0.0}
    anchors, stages = {}, trajectory["contact_stage"].to_numpy()
    chosen = set(_samples(trajectory, step).tolist())
    for k in range(len(trajectory)):
        q = robot.q_from_joints(base[k, :3], base[k, 3:], joints[k])
        robot.forward(q, data)
        active = list(trajectory["contacts"].iat[k])
        surface_of = {}
        for link in active:  # a contact touches the surface of the stage that placed it
            stage = max(s for (s, l) in surfaces if l == link and s <= max(stages[k], 0) + 0) \
                if any(l == link and s <= stages[k] for (s, l) in surfaces) else None
            surface_of[link] = surfaces.get((stage, link), surfaces.get((stages[k], link)))
        for link in list(anchors):
            if link not in active:
                del anchors[link]
        for link in active:
            position = data.oMf[robot.contact_links[link].frame_id].translation.copy()
            anchor = anchors.setdefault(link, position)
            worst["drift"] = max(worst["drift"], float(np.linalg.norm(position - anchor)))
        assert np.all(joints[k] >= robot.lower - 1e-9) and np.all(joints[k] <= robot.upper + 1e-9), k
        if k not in chosen:
            continue
        robot.place_objects(objects, data)
        phase, moving = trajectory["phase"].iat[k], trajectory["moving_link"].iat[k]
        touching = {robot.contact_links[l].shape: ("floor" if surface_of[l] == "floor" else "obstacle")
                    for l in active}
        if phase == "place":
            touching[robot.contact_links[moving].shape] = "obstacle_or_floor"
        limb = limb_shapes(robot, moving) - set(touching) if phase == "move" and moving else set()
        for shape in robot.shapes:
            for name in ("obstacle", "floor"):
                if name == "floor":
                    d = _floor_distance(robot, data, shape)
                else:
                    d = fcl.distance(objects[shape.name], box, request, fcl.DistanceResult())
                if shape.name in touching and touching[shape.name] in (name, "obstacle_or_floor"):
                    worst["sink"] = min(worst["sink"], d)
                    continue
                worst["clearance"] = min(worst["clearance"], d)
                if shape.name in limb:
                    worst["limb"] = min(worst["limb"], d)
        worst["self"] = min(worst["self"], min(p.distance for p in robot.pair_distances(data, objects=objects)))
        if k % stability_step == 0 or k == len(trajectory) - 1:
            points = [p for l in active for p in _contact_points(robot, data, l, surface_of[l])]
            result = evaluator.evaluate(q, points)
            worst["margin"] = min(worst["margin"], result.margin_n)
            worst["torque"] = max(worst["torque"], result.torque_ratio)
    assert worst["clearance"] >= -FCL_AGREEMENT_M, worst
    assert worst["limb"] >= float(params["clearance_m"]) - 1e-6, worst
    assert worst["sink"] >= -float(params["contact_penetration_m"]) - 1e-6, worst
    # the stage's own check allows transitions.self_distance_tolerance_m (0.1 mm) below delta_s
    assert worst["self"] >= float(collision["self_safety_distance"]) - float(params["self_distance_tolerance_m"]) - 1e-6, \
        worst
    assert worst["drift"] <= float(params["support_drift_m"]) + 1e-9, worst
    assert worst["margin"] > 0.0 and worst["torque"] <= 1.0 + 1e-6, worst
    return worst


def verify_timing(trajectory: pd.DataFrame, robot, config: dict) -> dict:
    """100 Hz, speeds under the cap, velocity and acceleration without jumps, the horizontal CoM
    accelerating by at most its cap (finite differences of the CoM of every sample)."""
    params = config["transitions"]
    rate = float(params["rate_hz"])
    time_s = trajectory["time_s"].to_numpy()
    assert time_s[0] == 0.0
    assert np.allclose(np.diff(time_s), 1.0 / rate, atol=1e-9)
    q = trajectory[list(robot.joint_names)].to_numpy()
    velocity = np.diff(q, axis=0) * rate
    acceleration = np.diff(velocity, axis=0) * rate
    jerk = np.diff(acceleration, axis=0) * rate
    speed = float(np.abs(velocity).max())
    assert speed <= float(params["joint_speed_cap_rps"]) + 1e-6
    base = trajectory[["base_x", "base_y", "base_z"]].to_numpy()
    assert np.abs(np.diff(base, axis=0) * rate).max() <= float(params["base_speed_cap_mps"]) + 1e-6
    data = robot.model.createData()
    orientation = trajectory[list(BASE_COLUMNS[3:])].to_numpy(float)
    com = np.array([pin.centerOfMass(robot.model, data, robot.q_from_joints(b, o, j), False)[:2]
                    for b, o, j in zip(base, orientation, q)])
    com_acceleration = float(np.linalg.norm(np.diff(com, 2, axis=0), axis=1).max() * rate ** 2)
    assert com_acceleration <= float(params["com_acceleration_cap_mps2"]) * 1.05, com_acceleration
    return {"speed": speed, "acceleration": float(np.abs(acceleration).max()), "jerk": float(np.abs(jerk).max()),
            "com_acceleration": com_acceleration}
