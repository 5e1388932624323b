"""Time to generate the whole trajectory of each sample demo (transitions stage), printed as a table.

    .venv/bin/python bench/bench_transitions.py [--height 0.25] [--demos table_climb table_climb_small]

The upstream stages (ingest .. postures) run once into a temporary folder (their time is not counted);
then the trajectory is planned: the IK-tracked phases (plan), the per-sample checks (check: FCL
distances and the stability measure at every sample), and the whole stage through the runner
(artifacts included), wall and CPU time.  When the stage fails at a transition, the motion up to it is
timed instead (plan_motion(partial=True)) and the error printed; a failing upstream stage is listed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.summary import row as summary_row  # noqa: E402

from mcplan.config import load_config  # noqa: E402
from mcplan.errors import McplanError  # noqa: E402
from models import load_robot  # noqa: E402
from schemas.postures import POSTURES  # noqa: E402
from stages.runner import run_stage  # noqa: E402
import stages.transitions.motion as motion_module  # noqa: E402
from stages.transitions import read_contact_stage_specs  # noqa: E402

UPSTREAM = ("ingest", "contacts", "retarget", "postures")


def timed_checks():
    """Wrap the checks of plan_motion to time them separately."""
    spent = {"check": 0.0}
    measure = motion_module.measure

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return measure(*args, **kwargs)
        finally:
            spent["check"] += time.perf_counter() - t0
    motion_module.measure = timed
    return spent


def bench_demo(demo: str, height: float, out: Path) -> dict:
    folder = ROOT / "data" / "raw" / demo
    for stage in UPSTREAM:
        try:
            run_stage(stage, folder, out_root=out, obstacle_height=height)
        except McplanError as exc:
            return {"demo": demo, "error": f"{stage}: {exc}"}
    spent = timed_checks()
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        outcome = run_stage("transitions", folder, out_root=out, obstacle_height=height, force=True)
    except McplanError as exc:
        return bench_partial(demo, out, height, str(exc))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    summary = outcome.manifest["summary"]
    return {"demo": demo, "stages": "C0..C8", "samples": summary["samples"], "motion_s": summary["duration_s"],
            "wall_s": wall, "cpu_s": cpu, "check_s": spent["check"], "plan_s": wall - spent["check"]}


def bench_partial(demo: str, out: Path, height: float, error: str) -> dict:
    """The stage failed: time the motion up to the failing transition (plan_motion(partial=True))."""
    config = load_config(None, ())
    robot = load_robot(config["model"])
    specs = read_contact_stage_specs(out / f"robot_h{height:.3f}" / "postures" / POSTURES, robot)
    spent = timed_checks()
    wall, cpu = time.perf_counter(), time.process_time()
    motion = motion_module.plan_motion(robot, specs, (0.8, 1.2, height), config["transitions"], config["postures"],
                                     config["model"], partial=True)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"demo": demo, "stages": f"C0..C{int(motion.contact_stage.max())}", "samples": len(motion.time_s),
            "motion_s": float(motion.time_s[-1]), "wall_s": wall, "cpu_s": cpu, "check_s": spent["check"],
            "plan_s": wall - spent["check"], "error": error}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=float, default=0.25)
    parser.add_argument("--demos", nargs="+", default=["table_climb", "table_climb_small"])
    args = parser.parse_args(argv)
    load_robot(load_config(None, ())["model"])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for demo in args.demos:
            rows.append(bench_demo(demo, args.height, Path(tmp) / demo))
    print(f"transitions at obstacle height {args.height:.3f} m")
    print(f"{'demo':20s} {'stages':>7s} {'samples':>8s} {'motion s':>9s} {'plan s':>8s} {'check s':>8s} "
          f"{'total s':>8s} {'cpu s':>8s}")
    for row in rows:
        if "samples" not in row:
            print(f"{row['demo']:20s} failed: {row['error']}")
            continue
        print(f"{row['demo']:20s} {row['stages']:>7s} {row['samples']:8d} {row['motion_s']:9.2f} {row['plan_s']:8.2f} "
              f"{row['check_s']:8.2f} {row['wall_s']:8.2f} {row['cpu_s']:8.2f}")
    for row in rows:
        if "samples" in row:
            summary_row(f"transitions: whole trajectory, {row['demo']}",
                        f"{row['wall_s']:.1f} s for {row['motion_s']:.0f} s of motion")
    for row in rows:
        if "error" in row and "samples" in row:
            print(f"{row['demo']}: the stage fails: {row['error']}")


if __name__ == "__main__":
    main()
