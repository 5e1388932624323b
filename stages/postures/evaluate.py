"""Judge a stage posture: contacts reached, limits, collisions, stability — and name what binds.

A posture is accepted when, in this order of checking,

    joint_limit    every joint within its position limits (1e-6 rad)
    support        every support contact within `tolerances.support_m` of where it was held
    reach          every new contact within `tolerances.new_contact_m` of its target
    self_collision every checked self pair at least delta_s - `stage_clearance_slack_m` apart
    collision      every non-contact shape at least delta_s - slack from the floor and obstacle,
                   and no touching shape deeper than `contact_penetration` + slack
    stability      static equilibrium exists (margin > 0)
    torque         some equilibrium keeps every joint torque within its effort limit (ratio <= 1)

The first failed check is the binding constraint reported to the user, with
its excess in its own unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stages.postures.formulation import (ContactStageProblem, adjacent_pairs, contact_error, make_damper,
                                        orientation_error, touching_pairs)
from stages.postures.geometry import stability_contacts
from stages.ik import Kinematics


@dataclass
class PostureReport:
    q: np.ndarray
    support_errors: dict[str, float]        # m
    new_errors: dict[str, float]            # m
    orientation_errors: dict[str, float]    # rad, feet
    limit_violation: float                  # rad
    min_self_distance: float                # m
    min_obstacle_distance: float            # m, non-contact shapes to floor and obstacle
    max_contact_penetration: float          # m, touching shapes into their surface (>= 0)
    stability: object                       # stages.stability.StabilityResult
    com: np.ndarray
    binding: str | None = None              # the first failed check, None when accepted
    excess: float = 0.0                     # by how much (its unit: m, rad, N or -)
    detail: str = ""
    checks: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.binding is None


class PostureJudge:
    """Evaluates postures of one robot scene (its collision model and stability evaluator)."""

    def __init__(self, robot, collision, evaluator, corners: dict, params: dict):
        self.robot = robot
        self.collision = collision
        self.evaluator = evaluator
        self.corners = corners
        self.params = params
        self.kin = Kinematics(robot.model)

    def evaluate(self, q: np.ndarray, problem: ContactStageProblem) -> PostureReport:
        robot, params = self.robot, self.params
        kin = self.kin.update(q)
        data = kin.data
        damper = make_damper(robot, self.collision, problem, params["collision"],
                             float(params["stage_adjacent_safety_distance_m"]))
        groups = damper.distances(kin)
        obstacle = groups["obstacle"]
        adjacent = set(adjacent_pairs(robot, self.collision, touching_pairs(robot, problem)))
        next_to_contact = np.array([p in adjacent for p in obstacle.pairs], bool)
        groups["adjacent"], groups["obstacle_far"] = obstacle.subset(next_to_contact), obstacle.subset(~next_to_contact)
        lower, upper = robot.lower, robot.upper
        joints = robot.joint_array(q)
        violation = float(max(0.0, np.max(lower - joints), np.max(joints - upper)))
        links_on = {link: t.surface for link, t in problem.targets.items()}
        stability = self.evaluator.evaluate(q, stability_contacts(robot, data, links_on, self.corners))
        penetration = max(0.0, -groups["contact"].minimum()) if len(groups["contact"]) else 0.0
        report = PostureReport(
            q=np.array(q), com=kin.com(),
            support_errors={l: contact_error(robot, data, t) for l, t in problem.supports.items()},
            new_errors={l: contact_error(robot, data, t) for l, t in problem.new.items()},
            orientation_errors={l: orientation_error(robot, data, t) for l, t in problem.targets.items()
                                if t.rotation is not None and t.is_foot},
            limit_violation=violation, min_self_distance=groups["self"].minimum(),
            min_obstacle_distance=groups["obstacle"].minimum(), max_contact_penetration=penetration,
            stability=stability)
        self._judge(report, groups)
        return report

    def _judge(self, r: PostureReport, groups) -> None:
        p = self.params
        tol, col = p["tolerances"], p["collision"]
        slack = float(p["stage_clearance_slack_m"])
        support_tol, new_tol = float(tol["support_m"]), float(tol["new_contact_m"])
        worst_support = max(r.support_errors.items(), key=lambda kv: kv[1], default=("", 0.0))
        worst_new = max(r.new_errors.items(), key=lambda kv: kv[1], default=("", 0.0))
        worst_turn = max(r.orientation_errors.items(), key=lambda kv: kv[1], default=("", 0.0))
        self_min = float(col["self_safety_distance"]) - slack
        obstacle_min = float(col["obstacle_safety_distance"]) - slack
        sink_max = float(col["contact_penetration"]) + slack
        adjacent_min = float(p["stage_adjacent_safety_distance_m"]) - slack
        far, adjacent = groups["obstacle_far"].minimum(), groups["adjacent"].minimum()
        checks = [
            ("joint_limit", r.limit_violation > 1e-6, r.limit_violation, "rad beyond a joint limit"),
            ("support", worst_support[1] > support_tol, worst_support[1] - support_tol,
             f"m: support {worst_support[0]} moved {worst_support[1] * 1000:.2f} mm"),
            ("support", worst_turn[1] > float(p["stage_orientation_tolerance_rad"]), worst_turn[1],
             f"rad: sole {worst_turn[0]} turned"),
            ("reach", worst_new[1] > new_tol, worst_new[1] - new_tol,
             f"m: {worst_new[0]} ends {worst_new[1] * 1000:.1f} mm from its target"),
            ("self_collision", r.min_self_distance < self_min, self_min - r.min_self_distance,
             f"m: {_closest(groups['self'])} {r.min_self_distance * 1000:.1f} mm apart"),
            ("collision", far < obstacle_min, obstacle_min - far,
             f"m: {_closest(groups['obstacle_far'])} {far * 1000:.1f} mm from the scene"),
            ("collision", adjacent < adjacent_min, adjacent_min - adjacent,
             f"m: {_closest(groups['adjacent'])} {adjacent * 1000:.1f} mm from the scene"),
            ("collision", r.max_contact_penetration > sink_max, r.max_contact_penetration - sink_max,
             f"m: touching shape {_closest(groups['contact'])} sinks {r.max_contact_penetration * 1000:.1f} mm"),
            ("stability", r.stability.margin_n <= 0.0 or r.stability.status == "no_equilibrium",
             -r.stability.margin_n, "N: no static equilibrium in the friction cones"),
            ("torque", r.stability.torque_ratio > 1.0, r.stability.torque_ratio - 1.0,
             f"(ratio above 1): a joint torque exceeds its limit, ratio {r.stability.torque_ratio:.2f}"),
        ]
        for name, failed, _, _ in checks:
            r.checks[name] = r.checks.get(name, True) and not failed
        for name, failed, excess, detail in checks:
            if failed:
                r.binding, r.excess, r.detail = name, float(excess), detail
                return


def _closest(d) -> str:
    if not len(d):
        return "-"
    k = int(np.argmin(d.distance))
    return "-".join(d.pairs[k])
