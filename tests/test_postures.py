"""Acceptance of the postures stage on the sample demos (robot obstacle 0.25 m), through the runner.

Every check recomputes from the artifact itself: forward kinematics with
Pinocchio from the stored base and joints, FCL distances from the model's
shapes, and the stability measure on the achieved contact points — the
stage's own metric columns are only compared against those.
"""

from __future__ import annotations

from pathlib import Path

import fcl
import numpy as np
import pandas as pd
import pytest

import schemas.postures as S
from mcplan.config import load_config
from mcplan.errors import StageError
from mcplan.mcap_io import read_messages, summarize_mcap
from models import load_robot
from schemas import BASE_COLUMNS
from stages.postures.geometry import FEET, sole_corners, surface_key, surfaces
from stages.runner import run_stage
from stages.stability import ContactPoint, StabilityEvaluator

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
DEMOS = ("table_climb", "table_climb_small")
CONFIG = load_config(None, [])
P = CONFIG["postures"]
HEIGHT = 0.25
pytestmark = pytest.mark.slow  # whole-demo pipelines up to postures


@pytest.fixture(scope="module")
def out_roots(pipeline):
    """One output folder per demo (the session's): ingest and contacts run once and serve every obstacle height."""
    return {demo: pipeline.out_root(demo) for demo in DEMOS}


@pytest.fixture(scope="module", params=DEMOS)
def solved(request, pipeline):
    stage_dir = pipeline.run(request.param, "postures", obstacle_height=HEIGHT)
    outcome = run_stage("postures", RAW / request.param, out_root=pipeline.out_root(request.param),
                        obstacle_height=HEIGHT)  # a cache hit: the outcome with its manifest
    assert outcome.status == "cached" and outcome.stage_dir == stage_dir
    table = pd.read_parquet(stage_dir / S.POSTURES)
    stages = pd.read_parquet(pipeline.out_root(request.param) / "contacts" / "contact_stages.parquet")
    return outcome, table, stages


@pytest.fixture(scope="module")
def robot():
    return load_robot(CONFIG["model"])


def configuration(robot, row):
    return robot.q_from_joints([row[c] for c in BASE_COLUMNS[:3]], [row[c] for c in BASE_COLUMNS[3:]],
                               {j: row[j] for j in robot.joint_names})


def achieved(robot, data, link):
    return data.oMf[robot.contact_links[link].frame_id].translation


def test_all_nine_stages_solve_with_the_demo_contact_sets(solved):
    outcome, table, stages = solved
    assert outcome.manifest["status"] == "ok" and list(table["contact_stage"]) == list(range(9))
    assert [list(c) for c in table["contacts"]] == [list(c) for c in stages["contacts"]]
    assert (table["status"] == "solved").all()
    assert set(S.postures_schema(load_robot(CONFIG["model"]).joint_names).names) <= set(table.columns)


def test_supports_never_move_and_new_contacts_reach_their_targets(solved, robot):
    _, table, stages = solved
    previous = None
    for (_, row), (_, stage) in zip(table.iterrows(), stages.iterrows()):
        data = robot.forward(configuration(robot, row))
        for link in stage["contacts"]:
            target = np.array([row[S.link_column("target", link, a)] for a in S.AXES])
            error = np.linalg.norm(achieved(robot, data, link) - target)
            if link in stage["added"]:
                assert error <= P["tolerances"]["new_contact_m"], (row["contact_stage"], link, error)
            else:
                assert error <= P["tolerances"]["support_m"], (row["contact_stage"], link, error)
            if previous is not None and link in stage["support"]:  # the exact target of the stage before
                before = np.array([previous[S.link_column("target", link, a)] for a in S.AXES])
                assert np.array_equal(target, before), (row["contact_stage"], link)
        for foot in FEET:  # soles flat on the floor while they are contacts
            if foot in stage["contacts"]:
                z_axis = data.oMf[robot.contact_links[foot].frame_id].rotation[:, 2]
                assert z_axis[2] >= np.cos(0.01)
        previous = row


def test_targets_lie_on_their_surfaces(solved):
    _, table, stages = solved
    faces = surfaces((0.8, 1.2, HEIGHT))
    for (_, row), (_, stage) in zip(table.iterrows(), stages.iterrows()):
        for link, name in zip(stage["contacts"], stage["surfaces"]):
            target = np.array([row[S.link_column("target", link, a)] for a in S.AXES])
            assert abs(faces[surface_key(name)].height(target)) <= 1e-3, (row["contact_stage"], link)


def scene_objects():
    """The obstacle box and the floor (a thick box below z = 0: FCL's signed distance to a half-space is not
    dependable) as plain FCL objects, built here rather than taken from the stage."""
    box = fcl.CollisionObject(fcl.Box(0.8, 1.2, HEIGHT), fcl.Transform(np.array([0.4, 0.0, HEIGHT / 2])))
    floor = fcl.CollisionObject(fcl.Box(20.0, 20.0, 1.0), fcl.Transform(np.array([0.0, 0.0, -0.5])))
    return {"obstacle": box, "floor": floor}


def test_joints_within_limits_and_shapes_clear(solved, robot):
    _, table, stages = solved
    col = P["collision"]
    world = scene_objects()
    request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
    objects = robot.collision_objects()
    for (_, row), (_, stage) in zip(table.iterrows(), stages.iterrows()):
        q = configuration(robot, row)
        joints = robot.joint_array(q)
        assert np.all(joints >= robot.lower - 1e-6) and np.all(joints <= robot.upper + 1e-6)
        data = robot.forward(q)
        self_d = min(d.distance for d in robot.pair_distances(data, objects=objects))
        assert self_d >= col["self_safety_distance"] - 1e-3, (row["contact_stage"], self_d)
        touching = {(robot.contact_links[l].shape, "floor" if surface_key(s) == "floor" else "obstacle")
                    for l, s in zip(stage["contacts"], stage["surfaces"])}
        # shapes on a touching shape's body or its parent body (the upper arm over an elbow on the table)
        # keep the smaller adjacent clearance; every other shape keeps delta_s
        adjacent = set()
        for shape, name in touching:
            joint = robot.shape(shape).parent_joint
            bodies = {joint, robot.model.parents[joint]}
            adjacent |= {(s.name, name) for s in robot.shapes if s.parent_joint in bodies}
        robot.place_objects(objects, data)
        worst, worst_adjacent, deepest = np.inf, np.inf, 0.0
        for shape in objects:
            for name, obstacle in world.items():
                d = fcl.distance(objects[shape], obstacle, request, fcl.DistanceResult())
                if (shape, name) in touching:
                    deepest = max(deepest, -d)
                elif (shape, name) in adjacent:
                    worst_adjacent = min(worst_adjacent, d)
                else:
                    worst = min(worst, d)
        assert worst >= col["obstacle_safety_distance"] - 1e-3, (row["contact_stage"], worst)
        assert worst_adjacent >= P["stage_adjacent_safety_distance_m"] - 1e-3, (row["contact_stage"], worst_adjacent)
        assert deepest <= col["contact_penetration"] + 1e-3, (row["contact_stage"], deepest)
        assert row["min_obstacle_distance_m"] == pytest.approx(min(worst, worst_adjacent), abs=2e-3)


def test_stable_within_torque_limits_and_placement_never_worse(solved, robot):
    _, table, stages = solved
    evaluator = StabilityEvaluator(robot.model, P["stability"], friction=CONFIG["model"]["friction"])
    faces = surfaces((0.8, 1.2, HEIGHT))
    corners = {foot: sole_corners(robot, foot) for foot in FEET}
    for (_, row), (_, stage) in zip(table.iterrows(), stages.iterrows()):
        q = configuration(robot, row)
        data = robot.forward(q)
        contacts = []
        for link, name in zip(stage["contacts"], stage["surfaces"]):
            frame = robot.contact_links[link].frame_id
            joint = robot.model.frames[frame].parentJoint
            local = corners[link] if link in FEET else [np.zeros(3)]
            contacts += [ContactPoint(link, joint, data.oMf[frame].act(p), faces[surface_key(name)].normal)
                         for p in local]
        result = evaluator.evaluate(q, contacts)
        assert result.margin_n > 0 and result.torque_ratio <= 1.0, (row["contact_stage"], result.status)
        assert row["stability_margin_n"] == pytest.approx(result.margin_n, rel=1e-3, abs=1e-3)
        if np.isfinite(row["reference_margin_n"]):
            assert row["stability_margin_n"] >= row["reference_margin_n"] - 1e-6, row["contact_stage"]


def test_mcap_holds_one_posture_per_stage(solved):
    outcome, table, _ = solved
    path = outcome.stage_dir / S.MCAP
    summary = summarize_mcap(path)
    assert summary["topics"][S.TOPIC_LINKS]["schema"] == "foxglove.FrameTransforms"
    assert summary["topics"][S.TOPIC_CONTACTS]["schema"] == "foxglove.SceneUpdate"
    links = list(read_messages(path, S.TOPIC_LINKS))
    scenes = list(read_messages(path, S.TOPIC_CONTACTS))
    assert len(links) == len(scenes) == len(table)
    assert [t for _, t, _ in links] == [float(k) for k in table["contact_stage"]]
    arrows = [e for _, _, m in scenes[:1] for e in m["entities"] if e["id"] == "contacts"][0]["arrows"]
    assert len(arrows) == 2  # C0: one force arrow per sole


BINDINGS = "joint_limit|support|reach|self_collision|collision|stability|torque"


def test_at_031_m_every_stage_solves_or_the_stage_fails_clearly(out_roots, robot):
    """The thesis's second obstacle: either the robot's contact plan passes the same checks, or the stage
    fails with one message naming the best plan's failing stage, the binding check and by how much, and leaves
    no artifact.  (Two candidates: the search's length is bench_contact_plan's subject, not this test's.)"""
    import re

    folder = RAW / "table_climb_small"
    out = out_roots["table_climb_small"]
    for stage in ("ingest", "contacts", "retarget"):
        run_stage(stage, folder, out_root=out, obstacle_height=0.31)
    try:
        outcome = run_stage("postures", folder, out_root=out, obstacle_height=0.31,
                            sets=["postures.contact_plan.max_candidates=2"])
    except StageError as error:
        message = str(error)
        assert re.match(rf"stage postures: no contact plan holds COMAN: best of 2 candidates \(\d edits\) fails at "
                        rf"C\d ({BINDINGS}|margin) short by \d", message), message
        assert "\n" not in message
        assert not (out / "robot_h0.310" / "postures").exists()
        return
    table = pd.read_parquet(outcome.stage_dir / S.POSTURES)
    assert len(table) >= 9 and (table["stability_margin_n"] > 0).all() and (table["torque_ratio"] <= 1).all()
    for _, row in table.iterrows():
        joints = robot.joint_array(configuration(robot, row))
        assert np.all(joints >= robot.lower - 1e-6) and np.all(joints <= robot.upper + 1e-6)


def test_an_elbow_placed_after_its_hand_keeps_the_forearm_length(solved, robot):
    """LHand and LElbow sit on one rigid forearm: the elbow's target is on the circle the held hand allows."""
    _, table, stages = solved
    model = robot.model
    for side in "LR":
        hand, elbow = robot.contact_links[f"{side}Hand"], robot.contact_links[f"{side}Elbow"]
        length = np.linalg.norm(model.frames[hand.frame_id].placement.translation
                                - model.frames[elbow.frame_id].placement.translation)
        rows = [row for (_, row), (_, st) in zip(table.iterrows(), stages.iterrows())
                if f"{side}Elbow" in st["added"] and f"{side}Hand" in st["support"]]
        assert rows, f"no stage adds {side}Elbow after {side}Hand"
        for row in rows:
            hand_t = np.array([row[S.link_column("target", f"{side}Hand", a)] for a in S.AXES])
            elbow_t = np.array([row[S.link_column("target", f"{side}Elbow", a)] for a in S.AXES])
            assert np.linalg.norm(hand_t - elbow_t) == pytest.approx(length, abs=1e-3)


def test_a_placed_knee_is_held_with_its_shins_heading_in_later_stages(robot, config):
    """postures.held_pose_links: the stage that places a knee records its frame's rotation (with_held_poses); a
    later stage holds the knee's point at level 1 and, in a level of its own under the new contacts and above the
    posture, its shin's heading on the table (on the sample climbs C8 had turned the loaded left shin 70 degrees
    about its knee point from C7's, and in MuJoCo the knee ended 30 mm off its point)."""
    from types import SimpleNamespace

    import pinocchio as pin

    from stages.postures.formulation import (ContactStageProblem, Target, build_levels, orientation_error,
                                             touching_axis)
    from stages.postures.sequence import with_held_poses

    params = config["postures"]
    assert params["held_pose_links"] == ["LKnee", "RKnee"]
    top = surfaces((0.8, 1.2, 0.25))["top"]
    q = robot.home_q()
    data = robot.forward(q)
    knee_point = np.array([0.05, 0.06, 0.25])
    targets = {"LKnee": Target("LKnee", top, knee_point), "LHand": Target("LHand", top, np.array([0.36, 0.09, 0.25]))}
    scene = SimpleNamespace(params=params, robot=robot)
    held = with_held_poses(scene, targets, ["LKnee", "LHand"], q)
    knee_rotation = data.oMf[robot.contact_links["LKnee"].frame_id].rotation
    assert np.allclose(held["LKnee"].rotation, knee_rotation) and held["LKnee"].held_heading
    assert held["LHand"].rotation is None and not held["LHand"].held_heading  # a hand stays a point
    assert with_held_poses(scene, held, [], q) is held  # placed earlier: nothing new to record

    problem = ContactStageProblem(8, "LKnee", supports=held, new={}, weights={}, q_hint=q)
    levels = build_levels(robot, problem, dict(params["ik"], stage_com_weight=10.0, stage_release_com_weight=1000.0))
    assert [[t.name for t in level] for level in levels] == [["LKnee", "LHand"], [], ["heading LKnee"],
                                                             ["posture", "com"]]
    assert type(levels[0][0]).__name__ == "PointTask"  # the point is held exactly as before
    heading = levels[2][0]
    assert np.allclose(heading.axis, touching_axis(robot, "LKnee")) and np.allclose(heading.normal, [0, 0, 1])
    # the shin turned 0.2 rad about the vertical through the knee frame: 0.2 rad off in the judge's terms
    turned = Target("LKnee", top, knee_point, pin.exp3(np.array([0.0, 0.0, -0.2])) @ knee_rotation)
    axis_world = knee_rotation @ touching_axis(robot, "LKnee")
    if np.linalg.norm(axis_world[:2]) > 0.3:  # a shin standing upright has no heading on the table
        assert orientation_error(robot, data, turned) == pytest.approx(0.2, abs=1e-9)
