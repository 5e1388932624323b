"""The transitions stage on a small hand-made plan: COMAN standing in front of a 0.25 m box (C0), then
the left hand on the box top (C1), both postures solved with the IK library here.

The trajectory is read back from the artifacts and every check is redone independently: FCL
distances with our own collision objects (a thick box for the floor), contact frames by forward
kinematics, the stability measure on our own contact points, speeds by finite differences.
`verify_trajectory` (tests/helpers/transitions_checks.py) is shared with the sample-demo tests.
"""

from __future__ import annotations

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
from schemas.transitions import PHASES, TOPIC_CONTACTS, TOPIC_JOINTS, TOPIC_LINKS, TOPIC_SCENE
from stages.ik import (CollisionModel, ConfigurationLimit, FrameTask, Kinematics, NormalAlignmentTask, PointTask,
                       PostureTask, VelocityLimit, box_obstacle, floor_obstacle, robot_damper, robot_shapes, step,
                       task_errors)
from stages.runner import run_stage
from stages.transitions import plan_motion
from stages.transitions.checks import Metrics, check, closest_self_pair
from stages.transitions.inputs import ContactStageSpec
from stages.validate.plan_input import load_plan
from helpers.scenes import MINIMAL_SCENE
from helpers.transitions_checks import limb_shapes as _limb_shapes, verify_timing, verify_trajectory

SCENE = MINIMAL_SCENE
BOX = (0.8, 1.2, 0.25)
HAND_TARGET = np.array([0.06, 0.15, 0.25])   # on the box top, 6 cm behind the near edge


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
    damper = robot_damper(CollisionModel(shapes, obstacles, robot.self_collision_pairs),
                          contact_pairs=[("LFoot", "floor"), ("RFoot", "floor"), ("LForearm", "obstacle")])
    joints = ConfigurationLimit(model)
    levels, limits = [feet, hand, [posture]], [joints, VelocityLimit(model), damper]
    kin, q, exact = Kinematics(model), q0, False
    for _ in range(400):   # the caller's loop around stages.ik.step, to a fixed point
        result = step(kin.update(q), levels, limits, 0.05, first_level_exact=exact)
        exact, q = result.first_level_exact, joints.clip(pin.integrate(model, q, result.v * 0.05))
        if np.max(np.abs(result.v)) * 0.05 < 1e-5:
            break
    assert task_errors(kin.update(q), levels)["hand"] < 1e-6
    return q


def _write_upstream(out_root, robot, postures, contacts_of, surfaces_of):
    """A postures stage folder holding only what transitions reads: the robot's contact stages and their q*."""
    rows = []
    for stage, q in enumerate(postures):
        pos, quat = robot.base_from_q(q)
        contacts = contacts_of[stage]
        rows.append({"contact_stage": stage, "contacts": contacts, "surfaces": [surfaces_of[l] for l in contacts],
                     **dict(zip(BASE_COLUMNS, [*pos, *quat])), **robot.joints_from_q(q), "status": "solved"})
    folder = out_root / "robot_h0.250" / "postures"
    folder.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), folder / "postures.parquet")
    outputs = {p.name: sha256_file(p) for p in folder.glob("*.parquet")}
    write_json_atomic(folder / "manifest.json", {"stage": "postures", "status": "ok", "outputs": outputs})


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
    dampers, _ = tracker.dampers(shift)
    free = [d for d in dampers if {p[0] for p in d.pairs} == set(world.limb_shapes("RFoot"))]
    assert len(free) == 1 and np.allclose(free[0].safety, config["transitions"]["free_clearance_m"])
    scene = {o.name for o in world.obstacles}
    assert not any(("RFoot", o) in d.pairs for d in dampers if d is not free[0] for o in scene)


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
    assert set(trajectory["contact_stage"]) == {0, 1}
    phases = list(dict.fromkeys(trajectory["phase"]))
    assert trajectory["phase"].iloc[0] == "hold" and trajectory["phase"].iloc[-1] == "hold"
    assert {"move", "place", "settle"} <= set(phases) <= set(PHASES)
    for stage, q in ((0, q0), (1, q1)):
        hold = trajectory[(trajectory["contact_stage"] == stage) & (trajectory["phase"] == "hold")]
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
    assert sorted(zip(contacts["contact_stage"], contacts["link"])) == [(0, "LFoot"), (0, "RFoot"), (1, "LFoot"),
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
    assert closest["distance_m"] >= (config["postures"]["collision"]["self_safety_distance"]
                                     - config["transitions"]["self_distance_tolerance_m"])
    assert tuple(closest["pair"].split("-")) in robot.self_collision_pairs
    mcap = summarize_mcap(folder / "trajectory.mcap")
    assert {TOPIC_SCENE, TOPIC_LINKS, TOPIC_CONTACTS, TOPIC_JOINTS} <= set(mcap["topics"])
    assert mcap["topics"][TOPIC_LINKS]["messages"] == len(range(0, len(trajectory), 4))  # 25 Hz of 100 Hz
    assert mcap["end_s"] == pytest.approx(trajectory["time_s"].iloc[-1], abs=0.04)
    _, _, first = next(read_messages(folder / "trajectory.mcap", TOPIC_LINKS))
    assert len(first["transforms"]) == robot.model.njoints - 1
    # the validate stage reads the plan as it is
    plan = load_plan(folder / "trajectory.parquet", folder / "stage_contacts.parquet", robot.joint_names)
    assert sorted({c.contact_stage for c in plan.contacts}) == [0, 1]
    assert plan.mid_hold_time(1) > plan.mid_hold_time(0)


def test_unchanged_inputs_are_a_cache_hit(hand_plan, outcome):
    demo, out, _ = hand_plan
    again = run_stage("transitions", demo, out_root=out, obstacle_height=0.25)
    assert again.status == "cached" and again.manifest["outputs"] == outcome.manifest["outputs"]


def test_a_transition_that_cannot_be_made_stable_names_transition_and_phase(hand_plan, robot, config):
    _, _, (q0, q1) = hand_plan
    feet = {"LFoot": "floor", "RFoot": "floor"}
    specs = [ContactStageSpec(0, ["LFoot", "RFoot"], feet, ["LFoot", "RFoot"], [], [], q0),
             ContactStageSpec(1, ["RFoot", "LHand"], {"RFoot": "floor", "LHand": "obstacle_top"}, ["RFoot"], ["LHand"],
                              ["LFoot"], q1)]
    # releasing the left foot while the hand is still in the air: one sole cannot hold 1 kN of margin
    params = {**config["transitions"], "shift_margin_n": 1000.0}
    with pytest.raises(StageError, match=r"transition C0->C1, phase shift: no transition posture is statically "
                                         r"stable on Csup \['RFoot'\]"):
        plan_motion(robot, specs, BOX, params, config["postures"], config["model"])


@pytest.mark.slow  # plans the transitions and simulates the plan twice
def test_transitions_and_validate_from_scratch_are_byte_identical(hand_plan, outcome, robot, tmp_path):
    """Determinism: the same upstream artifacts planned and simulated again in a fresh output folder give
    byte-identical trajectory, summary, recording, validation and simulation artifacts (times in them come
    from the plan's own axis; wall-clock timings live only in manifests)."""
    import shutil

    demo, out, _ = hand_plan
    fresh = tmp_path / "out"
    for stage in ("robot_h0.250/postures",):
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


def test_the_self_distance_check_allows_its_documented_tolerance_and_no_more(config):
    """transitions.self_distance_tolerance_m (0.1 mm): table_climb's C7->C8 settle slid RThighLowLeg along LLowLeg at
    9.992 mm from delta_s = 10 mm and the exact check stopped the stage; 9.85 mm still fails, naming the pair."""
    params = dict(config["transitions"])
    assert params["self_distance_tolerance_m"] == 0.0001
    n = 20
    metrics = Metrics(**{name: np.zeros(n) for name in Metrics.__dataclass_fields__})
    metrics.self_distance_m = np.full(n, 0.02)
    metrics.self_pair = np.full(n, "LElb-RElb", dtype=object)
    metrics.stability_margin_n[:] = 50.0
    metrics.clearance_m[:], metrics.limb_clearance_m[:] = 0.05, np.inf
    metrics.contact_gap_m[:], metrics.contact_other_m[:] = 0.0, 0.05
    time_s = np.arange(n) * 0.01
    labels, phases = ["C7->C8"] * n, ["settle"] * n
    metrics.self_distance_m[7], metrics.self_pair[7] = 0.009992, "RThighLowLeg-LLowLeg"
    check(metrics, params, 0.01, labels, phases, time_s)  # 8 um under delta_s: passes
    metrics.self_distance_m[9], metrics.self_pair[9] = 0.00985, "RThighLowLeg-LLowLeg"
    with pytest.raises(StageError, match=r"C7->C8, phase settle, t = 0.09 s: self-collision distance below 0.01 m "
                                         r"\(0.00985, RThighLowLeg-LLowLeg\)"):
        check(metrics, params, 0.01, labels, phases, time_s)
    with pytest.raises(StageError, match=r"t = 0.07 s: self-collision"):  # and with no tolerance, the old exact check
        check(metrics, {**params, "self_distance_tolerance_m": 0.0}, 0.01, labels, phases, time_s)
