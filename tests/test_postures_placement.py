"""Contact placement and stage failures on hand-built stage sequences (no demo needed).

C0 stands in front of a 0.25 m obstacle; C1 adds the left hand on the top.
Results are checked independently: forward kinematics with Pinocchio, the
stability measure re-evaluated on the achieved contact points.
"""

from __future__ import annotations

import numpy as np
import pytest

from mcplan.config import load_config
from mcplan.errors import StageError
from models import load_robot
from stages.postures.geometry import stability_contacts
from stages.postures.sequence import PostureScene, ContactStagePlan, solve_all, solve_sequence

HEIGHT = 0.25


@pytest.fixture(scope="module")
def scene():
    config = load_config(None, [])
    robot = load_robot(config["model"])
    return PostureScene(robot, config["postures"], config["model"], (0.8, 1.2, HEIGHT), 0.22)


def plans(robot, hand_ref):
    feet = {"LFoot": np.array([-0.22, 0.073, 0.0]), "RFoot": np.array([-0.22, -0.073, 0.0])}
    hint = robot.home_q(x=-0.22)
    floor = {"LFoot": "floor", "RFoot": "floor"}
    c0 = ContactStagePlan(0, ["LFoot", "RFoot"], ["LFoot", "RFoot"], [], "RFoot", {"LFoot": 1.0, "RFoot": 1.0},
                          floor, feet, hint)
    c1 = ContactStagePlan(1, ["LFoot", "RFoot", "LHand"], ["LFoot", "RFoot"], ["LHand"], "RFoot",
                          {"LFoot": 1.0, "RFoot": 1.0, "LHand": 1.0}, {**floor, "LHand": "obstacle_top"},
                          {**feet, "LHand": np.asarray(hand_ref, float)}, hint)
    return [c0, c1]


def independent_margin(scene, q, targets):
    data = scene.robot.forward(q)
    links_on = {link: t.surface for link, t in targets.items()}
    return scene.evaluator.evaluate(q, stability_contacts(scene.robot, data, links_on, scene.corners)).margin_n


@pytest.fixture(scope="module")
def badly_placed_hand(scene):
    """The left hand's reference at the very near edge and far out to the left: a poor lever against pushes."""
    return solve_all(scene, plans(scene.robot, (0.0, 0.25, HEIGHT)))


def test_a_hand_at_the_edge_is_moved_and_gains_margin(scene, badly_placed_hand):
    c1 = badly_placed_hand[1]
    reference = c1.reference_targets["LHand"].position
    target = c1.problem.new["LHand"].position
    assert c1.placement_moves >= 1
    assert np.linalg.norm(target - reference) > 0.01
    placed = independent_margin(scene, c1.report.q, c1.problem.targets)
    at_reference = c1.reference_report.stability.margin_n
    assert placed >= at_reference + 5.0, (placed, at_reference)  # measured: 60.3 N -> 69.7 N
    assert placed == pytest.approx(c1.report.stability.margin_n, abs=1e-6)


def test_placed_target_is_on_its_surface_inside_its_region(scene, badly_placed_hand):
    params = scene.params
    c1 = badly_placed_hand[1]
    target = c1.problem.new["LHand"].position
    reference = c1.reference_targets["LHand"].position
    assert abs(target[2] - HEIGHT) <= 1e-3
    assert np.linalg.norm(target[:2] - reference[:2]) <= params["placement_region_m"] + 1e-9
    margin = params["placement_edge_margin_m"]
    assert margin - 1e-9 <= target[0] <= 0.8 - margin + 1e-9 and abs(target[1]) <= 0.6 - margin + 1e-9
    # the scaled reference at x = 0 was clamped into the margin before the search started
    assert reference[0] == pytest.approx(margin)


def test_placed_posture_reaches_it_and_holds_the_feet(scene, badly_placed_hand):
    robot = scene.robot
    c0, c1 = badly_placed_hand
    data = robot.forward(c1.report.q)
    hand = data.oMf[robot.frame_id("l_hand")].translation
    assert np.linalg.norm(hand - c1.problem.new["LHand"].position) <= 0.005
    for foot, frame in (("LFoot", "l_sole"), ("RFoot", "r_sole")):
        held = c0.problem.targets[foot].position
        assert np.linalg.norm(data.oMf[robot.frame_id(frame)].translation - held) <= 0.001
        assert np.array_equal(c1.problem.targets[foot].position, held)  # a support never moves between stages
    q = robot.joint_array(c1.report.q)
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)


@pytest.mark.slow  # every foot advance is tried before the stage gives up
def test_unreachable_contact_fails_naming_stage_and_constraint(scene):
    # a hand on top of a 1.5 m wall: COMAN (about 1 m tall) cannot reach it
    tall = PostureScene(scene.robot, scene.params, scene.model_params, (0.8, 1.2, 1.5), 0.22)
    with pytest.raises(StageError) as error:
        solve_sequence(tall, plans(scene.robot, (0.1, 0.1, 1.5)), place=False)
    message = str(error.value)
    # the hand cannot close its last centimetres without dragging the feet: either check may bind first
    assert "C1 cannot be solved" in message
    assert ("reach not met" in message and "LHand ends" in message) or \
        ("support not met" in message and "Foot moved" in message), message
