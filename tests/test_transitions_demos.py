"""The transitions planner on both sample demos at robot obstacle height 0.25 m (upstream stages run once per
demo through the runner): a continuous trajectory through all 9 stages, every check redone from the
trajectory table (FCL, forward kinematics, the stability measure; every 4th sample and every phase
boundary, stability every 8th).  A transition that cannot be made collision-free or stable must fail with
an error naming the transition and the phase (tested on the hand-made plan in test_transitions.py, with
the runner path of the stage).

The upstream stages run through the session's pipeline fixture (shared with the postures tests): when one
of them fails on a demo, these tests fail with its error.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.transitions_checks import verify_timing, verify_trajectory
from schemas import BASE_COLUMNS
from stages.transitions import plan_motion, read_contact_stage_specs
from stages.transitions.artifacts import stage_contacts_table, trajectory_table
from stages.transitions.checks import closest_self_pair

pytestmark = pytest.mark.slow  # whole-demo pipelines
DEMOS = ("table_climb", "table_climb_small")
HEIGHT = 0.25


@pytest.fixture(scope="module", params=DEMOS)
def planned(request, pipeline, robot):
    """(demo name, its stage specs from the contacts and postures artifacts)."""
    postures_dir = pipeline.run(request.param, "postures", obstacle_height=HEIGHT)
    specs = read_contact_stage_specs(postures_dir / "postures.parquet", robot)
    return request.param, specs


def test_a_continuous_trajectory_through_all_stages(planned, robot, config):
    demo, specs = planned
    motion = plan_motion(robot, specs, (0.8, 1.2, HEIGHT), config["transitions"], config["postures"],
                         config["model"])
    trajectory = trajectory_table(robot, motion).to_pandas()
    reached = sorted(set(trajectory["contact_stage"]))
    assert reached == list(range(9)), demo
    stage_contacts = stage_contacts_table(robot, specs).to_pandas()
    holds = trajectory[trajectory["phase"] == "hold"].groupby("contact_stage").size()
    assert (holds >= 100).all() and list(holds.index) == reached
    verify_timing(trajectory, robot, config)
    worst = verify_trajectory(robot, trajectory, stage_contacts, (0.8, 1.2, HEIGHT), config, step=4,
                              stability_step=8)
    assert worst["drift"] <= 0.002
    # every 100 Hz sample, every checked self-collision pair (all 240 pairs more than three joints apart), FCL
    safety = float(config["postures"]["collision"]["self_safety_distance"])
    distance, pair, time_s = closest_self_approach(robot, trajectory)
    # ... within the check's documented tolerance (transitions.self_distance_tolerance_m, 0.1 mm: table_climb's
    # C7->C8 settle slides RThighLowLeg along LLowLeg at 9.992 mm)
    assert distance >= safety - float(config["transitions"]["self_distance_tolerance_m"]), (demo, pair, time_s, distance)
    # what the manifest records (the stage postures hold several pairs at delta_s: the named one may differ
    # from FCL's by a tie)
    summary = closest_self_pair(motion.metrics, motion.time_s)
    assert summary["distance_m"] == pytest.approx(distance, abs=2e-5)
    assert tuple(summary["pair"].split("-")) in robot.self_collision_pairs


def closest_self_approach(robot, trajectory) -> tuple[float, tuple[str, str], float]:
    """(distance, pair, time) of the closest approach of any checked self-collision pair, over every sample."""
    data, objects = robot.create_data(), robot.collision_objects()
    joints = trajectory[robot.joint_names].to_numpy()
    base = trajectory[list(BASE_COLUMNS)].to_numpy()
    best = (np.inf, None, None)
    for k in range(len(trajectory)):
        robot.forward(robot.q_from_joints(base[k, :3], base[k, 3:], joints[k]), data)
        nearest = min(robot.pair_distances(data, objects=objects), key=lambda p: p.distance)
        if nearest.distance < best[0]:
            best = (nearest.distance, (nearest.shape_a, nearest.shape_b), float(trajectory["time_s"].iat[k]))
    return best
