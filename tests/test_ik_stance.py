"""A whole COMAN posture through the IK core and the stability measure with the project's parameters:
both soles held flat on the floor (level 1), both hands onto the top of a 0.25 m box (level 2), the
home posture as hint (level 3), every self-collision pair and the obstacle dampers active."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from mcplan.config import load_config
from models import load_robot
from stages.ik import (CollisionModel, ConfigurationLimit, DamperSettings, FrameTask, Kinematics, PointTask,
                       PostureTask, VelocityLimit, box_obstacle, floor_obstacle, robot_damper, robot_shapes, step,
                       task_errors)
from stages.stability import StabilityEvaluator, point_contacts_on_frame, rectangle_corners

BOX = (0.8, 1.2, 0.25)
HANDS = {"l_hand": np.array([0.05, 0.12, 0.25]), "r_hand": np.array([0.05, -0.12, 0.25])}


@pytest.fixture(scope="module")
def solved():
    config = load_config()
    params = config["postures"]
    ik_p, col_p = params["ik"], params["collision"]
    robot = load_robot()
    model = robot.model
    q0 = robot.home_q(x=-0.22)
    kin = Kinematics(model).update(q0)
    feet = [FrameTask(f, frame_id=robot.frame_id(f), target=kin.frame_pose(robot.frame_id(f)).copy(),
                      gain=ik_p["task_gain"]) for f in ("l_sole", "r_sole")]
    hands = [PointTask(f, frame_id=robot.frame_id(f), target=t, gain=ik_p["task_gain"]) for f, t in HANDS.items()]
    posture = [PostureTask("posture", q_hint=q0, gain=ik_p["posture_gain"])]
    collision = CollisionModel(robot_shapes(robot.shapes),
                               [floor_obstacle("floor"), box_obstacle("box", BOX, (BOX[0] / 2, 0.0, BOX[2] / 2))],
                               robot.self_collision_pairs)
    damper = robot_damper(
        collision, DamperSettings(col_p["self_influence_distance"], col_p["self_safety_distance"], col_p["self_gain"]),
        DamperSettings(col_p["obstacle_influence_distance"], col_p["obstacle_safety_distance"], col_p["obstacle_gain"]),
        contact_pairs=[("LFoot", "floor"), ("RFoot", "floor"), ("LForearm", "box"), ("RForearm", "box")],
        allowed_penetration=col_p["contact_penetration"], contact_gain=col_p["contact_gain"])
    joints = ConfigurationLimit(model)
    limits = [joints, VelocityLimit(model, base_velocity_limit=ik_p["base_velocity_limit"]), damper]
    levels, dt = [feet, hands, posture], ik_p["dt"]
    q, result, converged = q0.copy(), None, False
    for _ in range(ik_p["max_iterations"]):   # the caller's loop: step, integrate, stop at a fixed point
        result = step(kin.update(q), levels, limits, dt, ik_p["damping"], ik_p["backend"],
                      result is not None and result.first_level_exact)
        assert result.failed_level != 0, result.status
        q = joints.clip(pin.integrate(model, q, result.v * dt))
        if np.max(np.abs(result.v)) * dt < ik_p["step_tolerance"]:
            converged = True
            break
    return robot, params, config, Solved(q, converged, task_errors(kin.update(q), levels), joints.violation(q)), damper


@dataclass
class Solved:
    q: np.ndarray
    converged: bool
    task_errors: dict[str, float]
    limit_violation: float


def test_stance_reaches_its_contacts(solved):
    robot, params, _, result, damper = solved
    tol = params["tolerances"]
    assert result.converged
    assert result.task_errors["l_sole"] <= tol["support_m"] and result.task_errors["r_sole"] <= tol["support_m"]
    assert result.task_errors["l_hand"] <= tol["new_contact_m"] and result.task_errors["r_hand"] <= tol["new_contact_m"]
    assert result.limit_violation == 0.0
    col = params["collision"]
    groups = damper.distances(Kinematics(robot.model).update(result.q))
    assert groups["self"].minimum() >= col["self_safety_distance"] - 1e-3
    assert groups["obstacle"].minimum() >= col["obstacle_safety_distance"] - 1e-3
    assert groups["contact"].minimum() >= -col["contact_penetration"] - 1e-4   # forearms touch, do not sink


def test_stance_is_stable(solved):
    robot, params, config, result, _ = solved
    data = robot.forward(result.q)
    contacts = []
    for link, frame in (("LFoot", "l_sole"), ("RFoot", "r_sole")):
        contacts += point_contacts_on_frame(robot.model, data, robot.frame_id(frame),
                                            rectangle_corners(0.2, 0.1, centre=(0.03, 0.0)), (0, 0, 1), link)
    hands = []
    for link, frame in (("LHand", "l_hand"), ("RHand", "r_hand")):
        hands += point_contacts_on_frame(robot.model, data, robot.frame_id(frame), [np.zeros(3)], (0, 0, 1), link)
    evaluator = StabilityEvaluator(robot.model, params["stability"], config["model"]["friction"],
                                   effort_limit=robot.model.effortLimit)
    with_hands = evaluator.evaluate(result.q, contacts + hands)
    assert with_hands.feasible and with_hands.margin_n > 5.0 and with_hands.torque_ratio < 1.0
    feet_only = evaluator.evaluate(result.q, contacts)
    assert with_hands.margin_n >= feet_only.margin_n - 1e-6
