"""Benchmark of the IK core and the stability measure, and a side-by-side with pink.

    .venv/bin/python bench/bench_ik.py [--repeats N]

Problem (the same for both libraries): COMAN standing 0.22 m in front of a
0.25 m box, both soles held flat where they are, both hands to points on the
box top at x = 0.05 m, y = +-0.12 m, a posture task towards the home posture;
joint position and velocity limits; the self-collision pairs of
models/robot.py (240: every shape pair more than three joints apart, clear at q = 0).

- "IK iteration, all pairs active": every self-collision pair gives a damper
  row (influence distance 1 m), obstacle pairs at their default influence.
- "IK iteration, defaults": the config's influence distances.
- pink: one weighted QP per iteration (soles cost 1e3, hands 1, posture
  1e-2), DAQP through qpsolvers, configuration and velocity limits, its
  self-collision barrier on the same pairs (Pinocchio/coal distances);
  pink has no hierarchy, so the comparison is per iteration and per solve
  (skipped when pink, the `bench` extra, is not installed).
Timings: median and 95th percentile over all iterations of `repeats` solves.
The machine is shared; the minimum is printed too.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.summary import row as summary_row  # noqa: E402

from mcplan.config import load_config  # noqa: E402
from models import load_robot  # noqa: E402
from stages.ik import (CollisionDamper, CollisionModel, ConfigurationLimit, DamperSettings, FrameTask,  # noqa: E402
                       Kinematics, Limit, PointTask, PostureTask, Task, VelocityLimit, box_obstacle, floor_obstacle,
                       make_backend, robot_damper, robot_shapes, step, task_errors)
from stages.stability import StabilityEvaluator, point_contacts_on_frame, rectangle_corners  # noqa: E402

BOX = (0.8, 1.2, 0.25)
HAND_TARGETS = {"l_hand": np.array([0.05, 0.12, 0.25]), "r_hand": np.array([0.05, -0.12, 0.25])}
CONTACT_PAIRS = [("LFoot", "floor"), ("RFoot", "floor"), ("LForearm", "box"), ("RForearm", "box")]


@dataclass
class Problem:
    levels: list[list[Task]]
    limits: list[Limit]
    joints: ConfigurationLimit
    damper: CollisionDamper
    dt: float
    damping: float
    solver: object


def build_ik(robot, params, self_influence=None):
    ik_p, col_p = params["ik"], params["collision"]
    model = robot.model
    q0 = robot.home_q(x=-0.22)
    kin = Kinematics(model).update(q0)
    feet = [FrameTask(f, frame_id=robot.frame_id(f), target=kin.frame_pose(robot.frame_id(f)).copy(),
                      gain=ik_p["task_gain"]) for f in ("l_sole", "r_sole")]
    hands = [PointTask(f, frame_id=robot.frame_id(f), target=t, gain=ik_p["task_gain"])
             for f, t in HAND_TARGETS.items()]
    posture = [PostureTask("posture", q_hint=q0, gain=ik_p["posture_gain"])]
    collision = CollisionModel(robot_shapes(robot.shapes),
                               [floor_obstacle("floor"), box_obstacle("box", BOX, (BOX[0] / 2, 0, BOX[2] / 2))],
                               robot.self_collision_pairs)
    self_settings = DamperSettings(self_influence or col_p["self_influence_distance"],
                                   col_p["self_safety_distance"], col_p["self_gain"])
    obstacle_settings = DamperSettings(col_p["obstacle_influence_distance"], col_p["obstacle_safety_distance"],
                                       col_p["obstacle_gain"])
    damper = robot_damper(collision, self_settings, obstacle_settings, CONTACT_PAIRS,
                          allowed_penetration=col_p["contact_penetration"], contact_gain=col_p["contact_gain"])
    joints = ConfigurationLimit(model)
    limits = [joints, VelocityLimit(model, base_velocity_limit=ik_p["base_velocity_limit"]), damper]
    problem = Problem([feet, hands, posture], limits, joints, damper, ik_p["dt"], ik_p["damping"],
                      make_backend(ik_p["backend"]))
    return problem, q0


def time_ik(problem, q0, max_iterations, step_tolerance, repeats):
    """The caller's loop around stages.ik.step (step, integrate, clip), each iteration timed."""
    model = problem.joints.model
    kin = Kinematics(model)
    step_times, solve_times, rows = [], [], []
    for _ in range(repeats):
        q, exact = q0.copy(), False
        start = time.perf_counter()
        for _ in range(max_iterations):
            t = time.perf_counter()
            result = step(kin.update(q), problem.levels, problem.limits, problem.dt, problem.damping,
                          problem.solver, exact)
            exact = result.first_level_exact
            q = problem.joints.clip(pin.integrate(model, q, result.v * problem.dt))
            step_times.append(time.perf_counter() - t)
            if np.max(np.abs(result.v)) * problem.dt < step_tolerance:
                break
        solve_times.append(time.perf_counter() - start)
        for x in (q0, q):
            constraint = problem.damper.compute_qp_inequalities(kin.update(x), problem.dt)
            rows.append(0 if constraint.inactive else len(constraint.h))
    errors = task_errors(kin.update(q), problem.levels)
    return np.array(step_times), np.array(solve_times), (min(rows), max(rows)), (q, errors,
                                                                                   problem.damper.distances(kin))


def pink_problem(robot, q0, gain, posture_gain):
    import coal
    import pink
    from pink.barriers import SelfCollisionBarrier
    from pink.tasks import FrameTask as PinkFrameTask
    from pink.tasks import PostureTask as PinkPostureTask

    model = robot.model
    geometry = pin.GeometryModel()
    for shape in robot.shapes:
        shape_geometry = coal.Capsule(shape.radius, shape.length) if shape.kind == "capsule" else coal.Box(*shape.size)
        geometry.addGeometryObject(pin.GeometryObject(shape.name, shape.parent_joint, shape.placement, shape_geometry))
    names = [g.name for g in geometry.geometryObjects]
    for a, b in robot.self_collision_pairs:
        geometry.addCollisionPair(pin.CollisionPair(names.index(a), names.index(b)))
    data = model.createData()
    configuration = pink.Configuration(model, data, q0, collision_model=geometry,
                                       collision_data=pin.GeometryData(geometry))
    tasks = []
    for frame in ("l_sole", "r_sole"):
        task = PinkFrameTask(frame, position_cost=1e3, orientation_cost=1e3, gain=gain)
        task.set_target(configuration.get_transform_frame_to_world(frame))
        tasks.append(task)
    for frame, target in HAND_TARGETS.items():
        task = PinkFrameTask(frame, position_cost=1.0, orientation_cost=0.0, gain=gain)
        task.set_target(pin.SE3(np.eye(3), target))
        tasks.append(task)
    posture = PinkPostureTask(cost=1e-2, gain=posture_gain)
    posture.set_target(q0)
    tasks.append(posture)
    barrier = SelfCollisionBarrier(n_collision_pairs=len(robot.self_collision_pairs), d_min=0.01)
    return configuration, tasks, [barrier]


def time_pink(robot, q0, params, iterations, repeats):
    import pink
    ik_p = params["ik"]
    dt = ik_p["dt"]
    times, solves, errors = [], [], None
    for _ in range(repeats):
        configuration, tasks, barriers = pink_problem(robot, q0, ik_p["task_gain"], ik_p["posture_gain"])
        start = time.perf_counter()
        for _ in range(iterations):
            t = time.perf_counter()
            velocity = pink.solve_ik(configuration, tasks, dt, solver="daqp", barriers=barriers, safety_break=False)
            configuration.integrate_inplace(velocity, dt)
            times.append(time.perf_counter() - t)
        solves.append(time.perf_counter() - start)
        errors = {f: float(np.linalg.norm(configuration.get_transform_frame_to_world(f).translation - t))
                  for f, t in HAND_TARGETS.items()}
    return np.array(times), np.array(solves), errors


def time_stability(robot, q, params, friction, repeats=300):
    data = robot.forward(q)
    contacts = []
    for link, frame in (("LFoot", "l_sole"), ("RFoot", "r_sole")):
        contacts += point_contacts_on_frame(robot.model, data, robot.frame_id(frame),
                                            rectangle_corners(0.2, 0.1, centre=(0.03, 0.0)), (0, 0, 1), link)
    for link, frame in (("LHand", "l_hand"), ("RHand", "r_hand")):
        contacts += point_contacts_on_frame(robot.model, data, robot.frame_id(frame), [np.zeros(3)], (0, 0, 1), link)
    out = {}
    for backend in ("daqp", "clarabel"):
        evaluator = StabilityEvaluator(robot.model, {**params["stability"], "backend": backend}, friction)
        times = []
        for _ in range(repeats if backend == "daqp" else repeats // 5):
            t = time.perf_counter()
            result = evaluator.evaluate(q, contacts)
            times.append(time.perf_counter() - t)
        out[backend] = (np.array(times), result)
    return out, len(contacts)


def ms(values, q=50):
    return f"{np.percentile(values, q) * 1e3:8.3f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    config = load_config()
    params = config["postures"]
    robot = load_robot()
    ik_p = params["ik"]

    rows_out = []
    results = {}
    for label, influence in (("all pairs active", 1.0), ("defaults", None)):
        problem, q0 = build_ik(robot, params, self_influence=influence)
        steps, solves, n_rows, result = time_ik(problem, q0, ik_p["max_iterations"], ik_p["step_tolerance"],
                                                args.repeats)
        results[label] = (steps, solves, result)
        rows_out.append((f"IK iteration, {label} ({n_rows[0]}-{n_rows[1]} damper rows)", steps))
        rows_out.append((f"IK solve, {label} ({len(steps) // args.repeats} iterations)", solves))
    ours_steps, ours_solves, (ours_q, ours_errors, ours_distances) = results["all pairs active"]
    iterations = len(ours_steps) // args.repeats
    has_pink = importlib.util.find_spec("pink") is not None
    if has_pink:
        pink_steps, pink_solves, pink_errors = time_pink(robot, q0, params, iterations, args.repeats)
        rows_out.append((f"pink iteration ({len(robot.self_collision_pairs)} barrier pairs)", pink_steps))
        rows_out.append((f"pink solve ({iterations} iterations)", pink_solves))
    stability, n_contacts = time_stability(robot, ours_q, params, config["model"]["friction"])
    rows_out.append((f"stability evaluation, daqp ({n_contacts} contact points)", stability["daqp"][0]))
    rows_out.append((f"stability evaluation, clarabel one LP ({n_contacts} points)", stability["clarabel"][0]))

    print(f"load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'':62s} {'median ms':>9s} {'p95 ms':>8s} {'min ms':>8s}")
    for label, values in rows_out:
        print(f"{label:62s} {ms(values)} {ms(values, 95)} {ms(values, 0)}")
    print()
    if has_pink:
        ratio = np.median(ours_steps) / np.median(pink_steps)
        print(f"time ratio ours / pink per iteration (all pairs active): {ratio:.2f}   (target <= 0.5)")
        print(f"time ratio ours / pink per solve:                        "
              f"{np.median(ours_solves) / np.median(pink_solves):.2f}")
    else:
        print("pink not installed (the `bench` extra): no comparison")
    print(f"IK per iteration median {np.median(ours_steps) * 1e3:.3f} ms (target <= 0.5 ms); "
          f"stability median {np.median(stability['daqp'][0]) * 1e3:.3f} ms (target <= 0.2 ms)")
    print("ours: task errors (mm)", {k: round(v * 1e3, 3) for k, v in ours_errors.items() if k != "posture"},
          f"min self distance {ours_distances['self'].minimum() * 1e3:.1f} mm")
    if has_pink:
        print("pink: hand errors (mm)", {k: round(v * 1e3, 3) for k, v in pink_errors.items()})
    summary_row("IK iteration (all pairs active), median", f"{np.median(ours_steps) * 1e3:.3f} ms", "<= 0.5 ms")
    defaults_steps = results["defaults"][0]
    summary_row(f"IK iteration ({len(robot.self_collision_pairs)} self pairs, default influence), median",
                f"{np.median(defaults_steps) * 1e3:.3f} ms", "<= 0.5 ms")
    if has_pink:
        summary_row("IK time per iteration, ours / pink", f"{ratio:.2f}", "<= 0.5")
    summary_row("stability + torque evaluation (daqp), median", f"{np.median(stability['daqp'][0]) * 1e3:.3f} ms",
                "<= 0.2 ms")
    s = stability["daqp"][1]
    print(f"stability of the final posture: {s.status}, margin {s.margin_n:.1f} N, CoM margin "
          f"{s.com_margin_m * 1e3:.1f} mm, torque ratio {s.torque_ratio:.3f}")


if __name__ == "__main__":
    main()
