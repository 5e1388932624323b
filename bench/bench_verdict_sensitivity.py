"""How firm is a verdict? The sample climbs' plans validated again under small changes of the physics.

    .venv/bin/python bench/bench_verdict_sensitivity.py [--demos table_climb table_climb_small] [--quick]

The plan of each demo (the pipeline up to transitions, reused from data/processed when up to date) is
played in MuJoCo once as configured and once per variation below, the plan itself unchanged. Each row
has the verdict, the failed criteria and the values that decide the sample climbs: the farthest planned
contact at mid-hold, the weakest contact force, the worst slip within a contact phase and the largest base
error. A verdict that flips under a 10 % change of a servo gain or of mu is a verdict near its thresholds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.summary import row as summary_row  # noqa: E402

from mcplan.config import load_config  # noqa: E402
from mcplan.errors import McplanError  # noqa: E402
from models import load_robot  # noqa: E402
from schemas.transitions import STAGE_CONTACTS, TRAJECTORY  # noqa: E402
from stages.runner import run_stage  # noqa: E402
from stages.validate import load_plan, validate_plan  # noqa: E402

UPSTREAM = ("ingest", "contacts", "retarget", "postures", "transitions")

# name -> (model: overrides, validate: overrides, relative model changes)
VARIATIONS = {
    "as configured": ({}, {}, {}),
    "servo kp, kd x 0.9": ({}, {}, {"servo_kp": 0.9, "servo_kd": 0.9}),
    "servo kp, kd x 1.1": ({}, {}, {"servo_kp": 1.1, "servo_kd": 1.1}),
    "MuJoCo mu 0.45": ({"friction": 0.45}, {}, {}),
    "MuJoCo mu 0.55": ({"friction": 0.55}, {}, {}),
    "no-slip pass, 5 iterations": ({"noslip_iterations": 5}, {}, {}),
    "press target 8 N": ({}, {"press_force_n": 8.0}, {}),
    "press target 12 N": ({}, {"press_force_n": 12.0}, {}),
    "1 ms physics step": ({"timestep": 0.001}, {}, {}),
}
QUICK = ("as configured", "servo kp, kd x 1.1", "MuJoCo mu 0.55")


def planned(demo: str, config: dict) -> Path:
    folder = ROOT / "data" / "raw" / demo
    for stage in UPSTREAM:
        outcome = run_stage(stage, folder, config=config)
    return outcome.stage_dir


def judge(robot, plan, config: dict, variation) -> tuple[dict, float]:
    model_set, validate_set, scale = variation
    model = {**config["model"], **model_set, **{k: config["model"][k] * f for k, f in scale.items()}}
    params = {**config["validate"], **validate_set}
    started = time.perf_counter()
    validation = validate_plan(plan, params, model, tuple(model["obstacle_size"]))[0]
    return validation, time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", nargs="+", default=["table_climb", "table_climb_small"])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    args = parser.parse_args(argv)
    config = load_config(None, ())
    robot = load_robot(config["model"])
    names = QUICK if args.quick else tuple(VARIATIONS)
    header = (f"{'demo':<18} {'variation':<28} {'verdict':>7} {'farthest cm':>11} {'weakest N':>9} "
              f"{'slip cm':>7} {'base cm':>7} {'wall s':>6}  failed")
    print(header)
    print("-" * len(header))
    for demo in args.demos:
        try:
            folder = planned(demo, config)
        except McplanError as exc:
            print(f"{demo:<18} not planned: {exc}")
            continue
        plan = load_plan(folder / TRAJECTORY, folder / STAGE_CONTACTS, robot.joint_names)
        passes = 0
        for name in names:
            validation, wall = judge(robot, plan, config, VARIATIONS[name])
            c = validation["criteria"]
            passes += validation["verdict"] == "pass"
            print(f"{demo:<18} {name:<28} {validation['verdict']:>7} "
                  f"{100 * c['contact_fidelity_position']['value']:>11.2f} {c['contact_fidelity_force']['value']:>9.1f} "
                  f"{100 * c['support_slip']['value']:>7.2f} {100 * c['no_fall_base_position']['value']:>7.2f} "
                  f"{wall:>6.1f}  {', '.join(validation['failed']) or '-'}", flush=True)
        summary_row(f"validate: {demo} passes under small physics changes", f"{passes} of {len(names)}",
                    f"{len(names)} of {len(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
