"""Benchmark of the COMAN model: kinematics, self-collision distances and simulation speed.

    .venv/bin/python bench/bench_model.py [--configs N] [--seconds S]

Prints one table (median over configurations; times per configuration).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.summary import row as summary_row  # noqa: E402

import numpy as np  # noqa: E402

from models import build_mujoco_scene, load_robot  # noqa: E402


def per_call_us(fn, inputs, repeat: int = 5) -> float:
    """Median over ``repeat`` rounds of the mean time per input, in microseconds."""
    rounds = []
    for _ in range(repeat):
        start = time.perf_counter()
        for x in inputs:
            fn(x)
        rounds.append((time.perf_counter() - start) / len(inputs) * 1e6)
    return statistics.median(rounds)


def bench_kinematics(robot, configs) -> float:
    model, data = robot.model, robot.create_data()
    frames = [c.frame_id for c in robot.contact_links.values()]

    def fk_and_jacobians(q):
        pin.computeJointJacobians(model, data, q)  # includes forward kinematics
        pin.updateFramePlacements(model, data)
        for fid in frames:
            pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    return per_call_us(fk_and_jacobians, configs)


def bench_distances(robot, configs) -> float:
    data, objects = robot.create_data(), robot.collision_objects()

    def all_pairs(q):
        pin.forwardKinematics(robot.model, data, q)
        robot.pair_distances(data, objects=objects)

    return per_call_us(all_pairs, configs)


def bench_ik_collision(robot, configs, within: float) -> float:
    """The IK's collision model on every checked pair: closed forms, and the broad phase at `within`."""
    from types import SimpleNamespace

    from stages.ik import CollisionModel, robot_shapes
    collision = CollisionModel(robot_shapes(robot.shapes), [], robot.self_collision_pairs)
    plan, data = collision.plan(collision.self_pairs), robot.create_data()
    kin = SimpleNamespace(data=data)

    def all_pairs(q):
        pin.forwardKinematics(robot.model, data, q)
        collision.place(kin)
        plan.evaluate(within)

    return per_call_us(all_pairs, configs)


def bench_simulation(robot, seconds: float) -> tuple[float, float]:
    scene = build_mujoco_scene(robot=robot)
    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    steps = int(round(seconds / scene.model.opt.timestep))
    start = time.perf_counter()
    scene.step(steps)
    elapsed = time.perf_counter() - start
    return steps / elapsed, seconds / elapsed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000, help="random configurations (default 1000)")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time of the standing scene (s)")
    args = parser.parse_args(argv)

    robot = load_robot()
    rng = np.random.default_rng(0)
    configs = [robot.random_q(rng) for _ in range(args.configs)]
    rows = [
        (f"Pinocchio FK + {len(robot.contact_links)} contact-frame Jacobians", f"{bench_kinematics(robot, configs):.1f}",
         "us / configuration"),
        (f"FCL signed distance, {len(robot.self_collision_pairs)} checked pairs (incl. FK, placing)",
         f"{bench_distances(robot, configs):.1f}", "us / configuration"),
        (f"IK collision model, {len(robot.self_collision_pairs)} pairs, every pair (closed forms)",
         f"{bench_ik_collision(robot, configs, np.inf):.1f}", "us / configuration"),
        (f"IK collision model, {len(robot.self_collision_pairs)} pairs, broad phase at 5 cm",
         f"{bench_ik_collision(robot, configs, 0.05):.1f}", "us / configuration"),
    ]
    steps_per_s, realtime = bench_simulation(robot, args.seconds)
    rows.append(("MuJoCo standing scene (implicitfast, 2 ms)", f"{steps_per_s:,.0f}",
                 f"steps / s ({realtime:.1f}x real time)"))

    width = max(len(r[0]) for r in rows)
    print(f"{'benchmark':{width}s}  {'value':>10s}  unit")
    print(f"{'-' * width}  {'-' * 10}  {'-' * 30}")
    for name, value, unit in rows:
        print(f"{name:{width}s}  {value:>10s}  {unit}")
        summary_row(name, f"{value} {unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
