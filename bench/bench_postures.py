"""Benchmark and feasibility study of the postures stage.

    .venv/bin/python bench/bench_postures.py [--demo table_climb] [--heights 0.20,0.25,0.31,0.35] [--quick]

1. Feasibility: the demo's upstream stages are run once per robot obstacle
   height (through the runner, into a temporary folder), then the stage
   sequence C0..C8 is solved as the stage does (look-ahead, placement).  For
   C3, C4, C6 and C8 the table says whether the stage solved and what binds:
   joints at a position limit, shapes at their safety distance (collision),
   the torque ratio, the stability margin; for a failed stage the check
   that failed and by how much.
2. Timing: median and p95 per IK iteration (every collision pair active in
   the damper), per stage solve (a plain solve, no placement), per stability
   evaluation, and per stage with placement (from the feasibility runs).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.summary import row as summary_row  # noqa: E402

from mcplan.config import load_config  # noqa: E402
from mcplan.errors import StageError  # noqa: E402
from models import load_robot  # noqa: E402
from schemas.contacts import CONTACT_STAGES  # noqa: E402
from schemas.retarget import CONTACT_REFS, POSTURE_HINTS  # noqa: E402
from stages.ik import ConfigurationLimit, Kinematics, VelocityLimit, make_backend, step  # noqa: E402
from stages.postures import formulation as F  # noqa: E402
from stages.postures.geometry import stability_contacts  # noqa: E402
from stages.postures.sequence import (PostureScene, ContactStageFailure, solve_all, solve_sequence,  # noqa: E402
                                      contact_stage_plans)
from stages.runner import run_stage  # noqa: E402

STUDIED = (3, 4, 6, 8)
LIMIT_TOLERANCE = 1e-3   # rad: a joint this close to a limit counts as at it
DISTANCE_TOLERANCE = 1e-3  # m: a pair this close to its safety distance counts as binding


def upstream(demo_dir: Path, out: Path, height: float):
    for stage in ("ingest", "contacts", "retarget"):
        run_stage(stage, demo_dir, out_root=out, obstacle_height=height)
    robot_dir = next(p for p in out.iterdir() if p.name == f"robot_h{height:.3f}")
    return (pd.read_parquet(out / "contacts" / CONTACT_STAGES),
            pd.read_parquet(robot_dir / "retarget" / CONTACT_REFS),
            pd.read_parquet(robot_dir / "retarget" / POSTURE_HINTS))


def binding_summary(scene, result) -> str:
    """What is at its bound in a solved posture."""
    robot, report, params = scene.robot, result.report, scene.params
    joints = robot.joint_array(report.q)
    at_limit = [n for n, v, lo, hi in zip(robot.joint_names, joints, robot.lower, robot.upper)
                if v - lo < LIMIT_TOLERANCE or hi - v < LIMIT_TOLERANCE]
    parts = []
    if at_limit:
        parts.append("limits " + " ".join(at_limit))
    col = params["collision"]
    if report.min_obstacle_distance <= params["stage_adjacent_safety_distance_m"] + DISTANCE_TOLERANCE or \
            report.min_obstacle_distance <= col["obstacle_safety_distance"] + DISTANCE_TOLERANCE:
        parts.append(f"collision {report.min_obstacle_distance * 1000:.1f} mm")
    if report.min_self_distance <= col["self_safety_distance"] + DISTANCE_TOLERANCE:
        parts.append(f"self {report.min_self_distance * 1000:.1f} mm")
    if report.max_contact_penetration >= col["contact_penetration"] - DISTANCE_TOLERANCE:
        parts.append(f"contact sinks {report.max_contact_penetration * 1000:.1f} mm")
    parts.append(f"torque {report.stability.torque_ratio:.2f}")
    return "; ".join(parts)


def feasibility(demo_dir: Path, heights, config) -> list[dict]:
    rows = []
    robot = load_robot(config["model"])
    with tempfile.TemporaryDirectory() as tmp:
        for height in heights:
            out = Path(tmp) / "out"
            contact_stages, refs, hints = upstream(demo_dir, out, height)
            scene = PostureScene(robot, config["postures"], config["model"], (0.8, 1.2, height), 0.22)
            plans = contact_stage_plans(robot, contact_stages, refs, hints)
            start = time.perf_counter()
            try:
                results, advance, attempts = solve_sequence(scene, plans)
                failure = None
            except StageError as error:
                results, advance, failure = [], None, str(error)
            wall = time.perf_counter() - start
            if failure:  # solve as far as it goes with the feet unmoved, to report the contact stages before
                try:
                    results = solve_all(scene, plans)
                except ContactStageFailure as stop:
                    failed_contact_stage, failed, results = stop.stage, stop, stop.results
            solved = {r.plan.stage: r for r in results}
            for k in STUDIED:
                if k in solved:
                    r = solved[k]
                    rows.append({"H": height, "stage": f"C{k}", "solved": "yes",
                                 "margin_n": r.report.stability.margin_n,
                                 "binds": binding_summary(scene, r), "solves": r.solves})
                elif failure and k == failed_contact_stage:
                    rows.append({"H": height, "stage": f"C{k}", "solved": "no", "margin_n": np.nan,
                                 "binds": f"{failed.report.binding}: {failed.report.detail}", "solves": 0})
                else:
                    rows.append({"H": height, "stage": f"C{k}", "solved": "-", "margin_n": np.nan,
                                 "binds": "not reached", "solves": 0})
            rows.append({"H": height, "stage": "all", "solved": "yes" if not failure else "no",
                         "margin_n": np.nan, "binds": failure or f"C0 feet advanced {advance * 100:.0f} cm",
                         "solves": sum(r.solves for r in results), "wall_s": wall})
    return rows


def timing(demo_dir: Path, config, quick: bool) -> dict:
    robot = load_robot(config["model"])
    with tempfile.TemporaryDirectory() as tmp:
        contact_stages, refs, hints = upstream(demo_dir, Path(tmp) / "out", 0.25)
    scene = PostureScene(robot, config["postures"], config["model"], (0.8, 1.2, 0.25), 0.22)
    plans = contact_stage_plans(robot, contact_stages, refs, hints)
    results, _, _ = solve_sequence(scene, plans)
    params = config["postures"]
    # one IK iteration with every pair in the damper active (influence distance large)
    stage = results[4]
    wide = dict(params["collision"], self_influence_distance=10.0, obstacle_influence_distance=10.0)
    levels = F.build_levels(robot, stage.problem, dict(params["ik"], stage_com_weight=params["stage_com_weight"]))
    damper = F.make_damper(robot, scene.collision, stage.problem, wide, params["stage_adjacent_safety_distance_m"])
    limits = [ConfigurationLimit(robot.model), VelocityLimit(robot.model), damper]
    dt, solver, kin = params["ik"]["dt"], make_backend(params["ik"]["backend"]), Kinematics(robot.model)
    q = stage.solution.q
    rows_active = len(damper.compute_qp_inequalities(kin.update(q), dt).G)
    iteration = _times(lambda: step(kin.update(q), levels, limits, dt, solver=solver), 50 if quick else 300)
    # plain stage solves (no approach, no placement) of every final stage problem from the stage before
    solve_times = []
    for before, result in zip(results[:-1], results[1:]):
        start = time.perf_counter()
        F.solve_levels(robot, scene.collision, result.problem, before.solution.q, params)
        solve_times.append(time.perf_counter() - start)
    data = robot.forward(q)
    links_on = {link: t.surface for link, t in stage.problem.targets.items()}
    contacts = stability_contacts(robot, data, links_on, scene.corners)
    stability = _times(lambda: scene.evaluator.evaluate(q, contacts), 50 if quick else 300)
    return {"pairs_active": rows_active, "iteration": iteration, "solve": solve_times, "stability": stability}


def _times(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def _ms(values) -> str:
    values = sorted(values)
    p95 = values[min(len(values) - 1, int(0.95 * len(values)))]
    return f"median {statistics.median(values) * 1000:7.2f} ms   p95 {p95 * 1000:7.2f} ms"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--demo", default="table_climb")
    parser.add_argument("--heights", default="0.20,0.25,0.31,0.35")
    parser.add_argument("--quick", action="store_true", help="fewer timing repeats, heights 0.25 and 0.31")
    args = parser.parse_args()
    config = load_config(None, [])
    demo_dir = ROOT / "data" / "raw" / args.demo
    heights = [0.25, 0.31] if args.quick else [float(h) for h in args.heights.split(",")]

    print(f"feasibility study, demo {args.demo}")
    print(f"{'H (m)':>6} {'stage':>5} {'solved':>6} {'margin N':>9} {'solves':>6}  binding / at bound")
    for row in feasibility(demo_dir, heights, config):
        wall = f"  ({row['wall_s']:.1f} s)" if "wall_s" in row else ""
        print(f"{row['H']:6.2f} {row['stage']:>5} {row['solved']:>6} {row['margin_n']:9.1f} {row['solves']:6d}  "
              f"{row['binds']}{wall}")

    t = timing(demo_dir, config, args.quick)
    print("\ntiming (H 0.25 m)")
    print(f"IK iteration, {t['pairs_active']} damper rows active : {_ms(t['iteration'])}   (target 0.5 ms)")
    print(f"plain stage solve (C1..C8)          : {_ms(t['solve'])}   (target 50 ms)")
    print(f"stability evaluation                : {_ms(t['stability'])}   (target 0.2 ms)")
    summary_row("postures: plain stage solve (C1..C8)", _ms(t["solve"]), "<= 50 ms")


if __name__ == "__main__":
    main()
