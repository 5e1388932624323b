"""The transitions stage on a small hand-made plan: COMAN standing in front of a 0.25 m box (C0), then
the left hand on the box top (C1), both postures solved with the IK library here.

The trajectory is read back from the artifacts and every check is redone independently: FCL
distances with our own collision objects (a thick box for the floor), contact frames by forward
kinematics, the stability measure on our own contact points, speeds by finite differences.
`verify_trajectory` is shared with the sample-demo tests (test_transitions_demos.py).
"""

from __future__ import annotations

import fcl
import numpy as np
import pandas as pd
import pinocchio as pin
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mcplan.artifacts import sha256_file, write_json_atomic
from mcplan.errors import StageError
from mcplan.mcap_io import read_messages, summarize_mcap
from schemas import BASE_COLUMNS, LINKS
from schemas.contacts import STAGES_SCHEMA
from schemas.transitions import PHASES, TOPIC_CONTACTS, TOPIC_JOINTS, TOPIC_LINKS, TOPIC_SCENE
from stages.ik import (CollisionModel, Damper, FrameTask, HierarchicalIK, JointBounds, NormalAlignmentTask,
                       PointTask, PostureTask, box_obstacle, floor_obstacle, robot_shapes)
from stages.runner import run_stage
from stages.stability import ContactPoint, StabilityEvaluator, rectangle_corners
from stages.transitions import plan_motion
from stages.transitions.checks import Metrics, check, closest_self_pair
from stages.transitions.inputs import StageSpec
from stages.validate.plan import load_plan
from scenes import MINIMAL_SCENE

SCENE = MINIMAL_SCENE
BOX = (0.8, 1.2, 0.25)
HAND_TARGET = np.array([0.06, 0.15, 0.25])   # on the box top, 6 cm behind the near edge
# FCL's capsule-box distances (GJK) and the stage's own closed forms agree to about 1e-5 m: a shape resting
# at zero distance may read as overlapping by that much here.
FCL_AGREEMENT_M = 5e-5
NORMALS = {"floor": (0, 0, 1), "obstacle_top": (0, 0, 1), "obstacle_front": (-1, 0, 0)}


# ----------------------------------------------------------------------------- independent checks

def _limb_shapes(robot, link: str) -> set[str]:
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
    surfaces = {(int(r.stage), r.link): r.surface for r in stage_contacts.itertuples()}
    joints = trajectory[robot.joint_names].to_numpy()
    base = trajectory[list(BASE_COLUMNS)].to_numpy()
    worst = {"clearance": np.inf, "limb": np.inf, "self": np.inf, "sink": np.inf, "drift": 0.0,
             "margin": np.inf, "torque": 0.0}
    anchors, stages = {}, trajectory["stage"].to_numpy()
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
        limb = _limb_shapes(robot, moving) - set(touching) if phase == "move" and moving else set()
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
    assert worst["self"] >= float(collision["self_safety_distance"]) - 1e-6, worst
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


# ----------------------------------------------------------------------------- the hand-made plan

def _solve_hand_posture(robot, q0):
    """C1: soles held where they are, the left hand's contact point on the box top, forearm frame z up."""
    model = robot.model
    data = robot.forward(q0)
    links = robot.contact_links
    feet = [FrameTask(link, frame_id=links[link].frame_id, target=data.oMf[links[link].frame_id].copy())
            for link in ("LFoot", "RFoot")]
    hand = [PointTask("hand", frame_id=links["LHand"].frame_id, target=HAND_TARGET),
            NormalAlignmentTask("normal", frame_id=links["LHand"].frame_id, weight=0.1)]
    posture = PostureTask("posture", gain=0.1, weight=0.01, q_hint=q0)
    shapes = robot_shapes(robot.shapes)
    obstacles = [floor_obstacle("floor"), box_obstacle("obstacle", BOX, (BOX[0] / 2, 0.0, BOX[2] / 2))]
    damper = Damper(CollisionModel(shapes, obstacles, robot.self_collision_pairs),
                    contact_pairs=[("LFoot", "floor"), ("RFoot", "floor"), ("LForearm", "obstacle")])
    result = HierarchicalIK(model, [feet, hand, [posture]], JointBounds(model), damper=damper).solve(q0, 400)
    assert result.task_errors["hand"] < 1e-6
    return result.q


def _write_upstream(out_root, robot, postures, contacts_of, surfaces_of):
    stages = []
    for stage in range(len(postures)):
        contacts = contacts_of[stage]
        before = contacts_of[max(stage - 1, 0)]
        stages.append({"stage": stage, "t_start": float(stage), "t_end": float(stage + 1), "contacts": contacts,
                       "surfaces": [surfaces_of[l] for l in contacts],
                       "support": [l for l in contacts if l in before],
                       "added": [l for l in contacts if l not in before],
                       "removed": [l for l in before if l not in contacts], "reference_link": "RFoot",
                       "high": [], "low": [], "dominant": contacts, "weights": [1.0] * len(contacts)})
    rows = []
    for stage, q in enumerate(postures):
        pos, quat = robot.base_from_q(q)
        row = {"stage": stage, **dict(zip(BASE_COLUMNS, [*pos, *quat])), **robot.joints_from_q(q), "status": "solved"}
        rows.append(row)
    folders = {"contacts": out_root / "contacts", "postures": out_root / "robot_h0.250" / "postures"}
    for name, folder in folders.items():
        folder.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(stages, schema=STAGES_SCHEMA), folders["contacts"] / "stages.parquet")
    pq.write_table(pa.Table.from_pylist(rows), folders["postures"] / "postures.parquet")
    for name, folder in folders.items():
        outputs = {p.name: sha256_file(p) for p in folder.glob("*.parquet")}
        write_json_atomic(folder / "manifest.json", {"stage": name, "status": "ok", "outputs": outputs})


@pytest.fixture(scope="module")
def hand_plan(tmp_path_factory, robot):
    """(demo folder, out root, the two postures)."""
    root = tmp_path_factory.mktemp("transitions")
    demo = root / "demo"
    demo.mkdir()
    (demo / "scene.yaml").write_text(SCENE)
    q0 = robot.home_q(x=-0.22)
    q1 = _solve_hand_posture(robot, q0)
    _write_upstream(root / "out", robot, [q0, q1], [["LFoot", "RFoot"], ["LFoot", "RFoot", "LHand"]],
                    {"LFoot": "floor", "RFoot": "floor", "LHand": "obstacle_top"})
    return demo, root / "out", (q0, q1)


@pytest.fixture(scope="module")
def outcome(hand_plan):
    demo, out, _ = hand_plan
    return run_stage("transitions", demo, out_root=out, obstacle_height=0.25)


@pytest.fixture(scope="module")
def trajectory(outcome):
    return pd.read_parquet(outcome.stage_dir / "trajectory.parquet")


def test_a_released_foot_keeps_free_clearance_only_while_its_leg_is_free(robot, config):
    """A foot out of contact through a whole transition gets the free-limb damper (its whole leg) in the
    phases in which nothing on that leg touches or moves; once its knee moves or touches, the knee's
    limb (and the margin damper) take over."""
    import pinocchio as pin

    from stages.transitions.geometry import World
    from stages.transitions.tracking import PhaseSpec, Tracker
    world = World(robot, (0.8, 1.2, 0.25))
    tracker = Tracker(world, config["transitions"], config["postures"])
    tracker.free_links = ("RFoot",)
    arms_and_left_knee = {"LHand": "obstacle_top", "RHand": "obstacle_top", "LElbow": "obstacle_top",
                          "RElbow": "obstacle_top", "LKnee": "obstacle_top"}
    shift = PhaseSpec("shift", "C7->C8", supports={}, touching=dict(arms_and_left_knee))
    assert tracker.free_limbs(shift) == set(world.limb_shapes("RFoot"))
    move = PhaseSpec("move", "C7->C8", supports={}, touching=dict(arms_and_left_knee),
                     moving={"RKnee": pin.SE3.Identity()}, margin_links=("RKnee",))
    assert tracker.free_limbs(move) == set()
    settle = PhaseSpec("settle", "C7->C8", supports={}, touching={**arms_and_left_knee, "RKnee": "obstacle_top"})
    assert tracker.free_limbs(settle) == set()
    # its damper keeps the leg free_clearance_m clear: 2.5 cm, beside the 1 cm of every other shape
    dampers = tracker.damper(shift).dampers
    free = [d for d in dampers if {p[0] for p in d._plan.names} == set(world.limb_shapes("RFoot"))]
    assert len(free) == 1 and np.allclose(free[0]._safety, config["transitions"]["free_clearance_m"])
    scene = {o.name for o in world.obstacles}
    assert not any(("RFoot", o) in d._plan.names for d in dampers if d is not free[0] for o in scene)


def test_a_moving_knee_carries_its_foot_in_its_limb(robot):
    """The moving limb kept clear of the scene is the chain up to the hip and everything below the link:
    a knee's limb holds the foot hanging from it, a hand's the arm, and nothing of the other limbs."""
    from stages.transitions.geometry import World
    world = World(robot, (0.8, 1.2, 0.25))
    knee = set(world.limb_shapes("RKnee"))
    assert {"RThighUpLeg", "RLowLeg", "RFootmot", "RFoot"} <= knee
    assert knee == set(world.limb_shapes("RFoot"))          # one chain: the foot's limb is the whole leg
    assert not knee & {"LFoot", "LLowLeg", "RForearm", "RElb"}
    assert {"RShp", "RElb", "RForearm"} <= set(world.limb_shapes("RHand"))
    assert _limb_shapes(robot, "RKnee") == knee             # the tests' own reading of the tree agrees


def test_the_trajectory_holds_both_postures_and_moves_the_hand_between(outcome, trajectory, hand_plan, robot):
    _, _, (q0, q1) = hand_plan
    assert outcome.manifest["status"] == "ok"
    assert set(trajectory["stage"]) == {0, 1}
    phases = list(dict.fromkeys(trajectory["phase"]))
    assert trajectory["phase"].iloc[0] == "hold" and trajectory["phase"].iloc[-1] == "hold"
    assert {"move", "place", "settle"} <= set(phases) <= set(PHASES)
    for stage, q in ((0, q0), (1, q1)):
        hold = trajectory[(trajectory["stage"] == stage) & (trajectory["phase"] == "hold")]
        assert len(hold) >= 100  # hold_s >= 1 s at 100 Hz
        assert np.abs(hold[robot.joint_names].to_numpy() - robot.joint_array(q)).max() < 1e-12
    moving = trajectory[trajectory["phase"].isin(["move", "place"])]
    assert set(moving["moving_link"]) == {"LHand"}
    assert all(list(c) == ["LFoot", "RFoot"] for c in moving["contacts"])
    last = trajectory.iloc[-1]
    assert list(last["contacts"]) == ["LFoot", "RFoot", "LHand"]
    data = robot.forward(robot.q_from_joints(last[list(BASE_COLUMNS[:3])].to_numpy(float),
                                             last[list(BASE_COLUMNS[3:])].to_numpy(float),
                                             last[robot.joint_names].to_numpy(float)))
    hand = data.oMf[robot.contact_links["LHand"].frame_id].translation
    assert np.linalg.norm(hand - HAND_TARGET) < 1e-5
    # on its way the hand rose above the box by over_edge_m before going across
    heights = []
    for row in trajectory[trajectory["phase"] == "move"].itertuples():
        q = robot.q_from_joints([row.base_x, row.base_y, row.base_z], [row.base_qw, row.base_qx, row.base_qy,
                                                                        row.base_qz],
                                [getattr(row, n) for n in robot.joint_names])
        heights.append(robot.forward(q).oMf[robot.contact_links["LHand"].frame_id].translation[2])
    assert max(heights) >= BOX[2] + 0.08 - 1e-3


def test_every_sample_is_collision_free_stable_and_within_limits(outcome, trajectory, robot, config):
    stage_contacts = pd.read_parquet(outcome.stage_dir / "stage_contacts.parquet")
    worst = verify_trajectory(robot, trajectory, stage_contacts, BOX, config, step=1, stability_step=2)
    assert worst["limb"] >= 0.03 and worst["self"] >= 0.01 and worst["drift"] <= 0.002
    # the stage's own columns agree with the independent measurement
    assert trajectory["clearance_m"].min() == pytest.approx(worst["clearance"], abs=1e-6)
    assert trajectory["stability_margin_n"].min() > 1.0


def test_timing_is_smooth_capped_and_chosen_from_the_path(trajectory, robot, config):
    timing = verify_timing(trajectory, robot, config)
    assert timing["speed"] > 0.3          # phases are as short as the cap allows, not padded
    assert timing["acceleration"] <= 30.0 + 1.0  # rad/s^2, the timing bound (+ finite-difference error)
    # the settle shifts the CoM from the feet towards the hand: its duration comes from the CoM's cap
    assert timing["com_acceleration"] > 0.5 * float(config["transitions"]["com_acceleration_cap_mps2"])
    durations = trajectory[trajectory["phase"] != "hold"].groupby("phase").size() / 100.0
    assert durations.min() >= 0.3


def test_artifacts_summary_and_recording(outcome, trajectory, robot, config):
    folder = outcome.stage_dir
    contacts = pd.read_parquet(folder / "stage_contacts.parquet")
    assert sorted(zip(contacts["stage"], contacts["link"])) == [(0, "LFoot"), (0, "RFoot"), (1, "LFoot"),
                                                                 (1, "LHand"), (1, "RFoot")]
    hand = contacts[contacts["link"] == "LHand"].iloc[0]
    assert hand["surface"] == "obstacle_top" and hand["nz"] == 1.0
    assert np.allclose(hand[["x", "y", "z"]].to_numpy(float), HAND_TARGET, atol=1e-5)
    summary = pd.read_parquet(folder / "transitions.parquet")
    assert list(summary["transition"]) == ["C0->C1"]
    row = summary.iloc[0]
    assert row["move_s"] > 0 and row["place_s"] > 0 and row["hold_s"] == pytest.approx(config["transitions"]["hold_s"])
    assert row["min_limb_clearance_m"] >= 0.03 and row["max_torque_ratio"] <= 1.0
    assert row["max_joint_speed_rps"] <= 1.0 + 1e-6
    closest = outcome.manifest["summary"]["min_self_distance"]  # over all checked pairs, every 100 Hz sample
    assert closest["distance_m"] == pytest.approx(row["min_self_distance_m"], abs=1e-5)
    assert closest["distance_m"] >= config["postures"]["collision"]["self_safety_distance"] - 1e-6
    assert tuple(closest["pair"].split("-")) in robot.self_collision_pairs
    mcap = summarize_mcap(folder / "trajectory.mcap")
    assert {TOPIC_SCENE, TOPIC_LINKS, TOPIC_CONTACTS, TOPIC_JOINTS} <= set(mcap["topics"])
    assert mcap["topics"][TOPIC_LINKS]["messages"] == len(range(0, len(trajectory), 4))  # 25 Hz of 100 Hz
    assert mcap["end_s"] == pytest.approx(trajectory["time_s"].iloc[-1], abs=0.04)
    _, _, first = next(read_messages(folder / "trajectory.mcap", TOPIC_LINKS))
    assert len(first["transforms"]) == robot.model.njoints - 1
    # the validate stage reads the plan as it is
    plan = load_plan(folder / "trajectory.parquet", folder / "stage_contacts.parquet", robot.joint_names)
    assert sorted({c.stage for c in plan.contacts}) == [0, 1]
    assert plan.mid_hold_time(1) > plan.mid_hold_time(0)


def test_unchanged_inputs_are_a_cache_hit(hand_plan, outcome):
    demo, out, _ = hand_plan
    again = run_stage("transitions", demo, out_root=out, obstacle_height=0.25)
    assert again.status == "cached" and again.manifest["outputs"] == outcome.manifest["outputs"]


def test_a_transition_that_cannot_be_made_stable_names_transition_and_phase(hand_plan, robot, config):
    _, _, (q0, q1) = hand_plan
    feet = {"LFoot": "floor", "RFoot": "floor"}
    specs = [StageSpec(0, ["LFoot", "RFoot"], feet, ["LFoot", "RFoot"], [], [], q0),
             StageSpec(1, ["RFoot", "LHand"], {"RFoot": "floor", "LHand": "obstacle_top"}, ["RFoot"], ["LHand"],
                       ["LFoot"], q1)]
    # releasing the left foot while the hand is still in the air: one sole cannot hold 1 kN of margin
    params = {**config["transitions"], "shift_margin_n": 1000.0}
    with pytest.raises(StageError, match=r"transition C0->C1, phase shift: no transition posture is statically "
                                         r"stable on Csup \['RFoot'\]"):
        plan_motion(robot, specs, BOX, params, config["postures"], config["model"])


def test_transitions_and_validate_from_scratch_are_byte_identical(hand_plan, outcome, robot, tmp_path):
    """Determinism: the same upstream artifacts planned and simulated again in a fresh output folder give
    byte-identical trajectory, summary, recording, validation and simulation artifacts (times in them come
    from the plan's own axis; wall-clock timings live only in manifests)."""
    import shutil

    demo, out, _ = hand_plan
    fresh = tmp_path / "out"
    for stage in ("contacts", "robot_h0.250/postures"):
        shutil.copytree(out / stage, fresh / stage)
    again = run_stage("transitions", demo, out_root=fresh, obstacle_height=0.25)
    assert again.status == "ran" and again.manifest["outputs"] == outcome.manifest["outputs"]
    first = run_stage("validate", demo, out_root=out, obstacle_height=0.25)
    second = run_stage("validate", demo, out_root=fresh, obstacle_height=0.25)
    assert first.manifest["outputs"] == second.manifest["outputs"]
    assert {"validation.json", "sim.parquet", "sim.mcap"} <= set(first.manifest["outputs"])


def test_a_self_collision_names_the_pair_and_the_sample(outcome, robot, config):
    """The sampled check fails on the first sample where any checked pair is closer than delta_s, naming it."""
    folder = outcome.stage_dir
    trajectory = pd.read_parquet(folder / "trajectory.parquet")
    n = len(trajectory)
    metrics = Metrics(**{name: np.zeros(n) for name in Metrics.__dataclass_fields__})
    metrics.self_distance_m = np.full(n, 0.05)
    metrics.self_pair = np.full(n, "LElb-RElb", dtype=object)
    metrics.self_distance_m[n // 2] = 0.004
    metrics.self_pair[n // 2] = "RShy-RLowLeg"
    metrics.stability_margin_n[:] = 50.0
    metrics.clearance_m[:], metrics.limb_clearance_m[:] = 0.05, np.inf
    metrics.contact_gap_m[:], metrics.contact_other_m[:] = 0.0, 0.05
    time_s = trajectory["time_s"].to_numpy()
    with pytest.raises(StageError, match=rf"t = {time_s[n // 2]:.2f} s: self-collision distance below 0.01 m "
                                         r"\(0.004, RShy-RLowLeg\)"):
        check(metrics, config["transitions"], 0.01, list(trajectory["transition"]), list(trajectory["phase"]), time_s)
    assert closest_self_pair(metrics, time_s) == {"distance_m": 0.004, "pair": "RShy-RLowLeg",
                                                  "time_s": round(float(time_s[n // 2]), 3)}
