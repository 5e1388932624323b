"""Benchmark of the validate stage: simulated seconds per wall second, logging and artifacts included.

    .venv/bin/python bench/bench_validate.py [--seconds S] [--repeat N]

Plans are hand-made (tests/helpers/handmade.py): COMAN standing still and
COMAN squatting, each S seconds long, followed by the stage's final hold.
One core: MuJoCo steps single-threaded. Prints one table; the real-time
factor (wall clock, and process CPU time, which a machine shared with other
work inflates less) counts the settle, the plan and the final hold as simulated time
and everything the stage does (scene build, physics, logging, criteria,
sim.parquet, sim.mcap, validation.json) as wall time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the hand-made plans are test code: tests/helpers/handmade.py
from bench.summary import row as summary_row  # noqa: E402

import pyarrow.parquet as pq  # noqa: E402

from helpers import handmade  # noqa: E402
from mcplan.artifacts import write_parquet  # noqa: E402
from mcplan.config import load_config  # noqa: E402
from models import build_mujoco_scene, load_robot  # noqa: E402
from schemas.validate import MCAP, SIM  # noqa: E402
from stages.validate import write_artifacts  # noqa: E402
from stages.validate.evaluate import evaluate  # noqa: E402
from stages.validate.plan_input import load_plan  # noqa: E402
from stages.validate.simulate import simulate  # noqa: E402

OBSTACLE = (0.8, 1.2, 0.25)


def make_plans(robot, folder: Path, seconds: float) -> dict[str, tuple[Path, Path]]:
    stand_q = robot.home_q(x=-0.3)
    contacts = handmade.stage_contacts_table(robot, stand_q, {"LFoot": "floor", "RFoot": "floor"})
    return {
        "standing": handmade.write_plan(folder / "standing", handmade.trajectory_table(
            robot, stand_q, seconds, ["LFoot", "RFoot"]), contacts),
        "squat": handmade.squat_plan(folder / "squat", robot, duration_s=seconds),
    }


def run_once(robot, paths, params: dict, model_params: dict, out: Path) -> dict:
    times = {}
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    plan = load_plan(*paths, robot.joint_names)
    scene = build_mujoco_scene(obstacle_size=OBSTACLE, friction=model_params["friction"], robot=robot,
                               params=model_params)
    t1 = time.perf_counter()
    log = simulate(scene, plan, params, OBSTACLE)
    t2 = time.perf_counter()
    validation, series = evaluate(plan, log, robot, params)
    t3 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    write_artifacts(out, validation, log, series, scene, params, OBSTACLE,
                    lambda table, name: write_parquet(table, out / name, metadata={}), {})
    t4 = time.perf_counter()
    times.update(setup=t1 - t0, simulate=t2 - t1, evaluate=t3 - t2, write=t4 - t3, total=t4 - t0,
                 cpu=time.process_time() - cpu0)
    simulated = log.settle["time_s"] + float(log.time_s[-1])
    steps = simulated / scene.model.opt.timestep
    return {"simulated_s": simulated, "steps_per_s": steps / times["simulate"], **times,
            "verdict": validation["verdict"], "rows": pq.read_metadata(out / SIM).num_rows,
            "mcap_mb": (out / MCAP).stat().st_size / 1e6}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="plan length (s)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per plan (median reported)")
    args = parser.parse_args(argv)
    config = load_config(None, ())
    robot = load_robot(config["model"])
    with tempfile.TemporaryDirectory() as tmp:
        plans = make_plans(robot, Path(tmp), args.seconds)
        header = (f"{'plan':<10} {'sim s':>6} {'setup s':>8} {'physics+log s':>14} {'criteria s':>11} "
                  f"{'write s':>8} {'total s':>8} {'cpu s':>6} {'steps/s':>8} {'x real (wall)':>13} {'x real (cpu)':>12} "
                  f"{'rows':>6} {'mcap MB':>8} "
                  f"{'verdict':>8}")
        print(header)
        print("-" * len(header))
        for name, paths in plans.items():
            runs = [run_once(robot, paths, config["validate"], config["model"], Path(tmp) / f"out_{name}_{i}")
                    for i in range(args.repeat)]
            med = {k: statistics.median(r[k] for r in runs) for k in runs[0] if isinstance(runs[0][k], float)}
            print(f"{name:<10} {med['simulated_s']:>6.1f} {med['setup']:>8.3f} {med['simulate']:>14.3f} "
                  f"{med['evaluate']:>11.3f} {med['write']:>8.3f} {med['total']:>8.3f} {med['cpu']:>6.3f} "
                  f"{med['steps_per_s']:>8.0f} {med['simulated_s'] / med['total']:>13.1f} "
                  f"{med['simulated_s'] / med['cpu']:>12.1f} {runs[0]['rows']:>6d} {med['mcap_mb']:>8.2f} "
                  f"{runs[0]['verdict']:>8}")
            summary_row(f"validate: {name} plan in MuJoCo, logging and MCAP included",
                        f"{med['simulated_s'] / med['total']:.1f}x real time", ">= 20x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
