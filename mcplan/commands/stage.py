"""`mcplan stage NAME DEMO_DIR`: run one stage on existing upstream artifacts."""

from __future__ import annotations

import json

from mcplan.commands.common import add_run_options
from stages.runner import STAGE_ORDER, run_stage


def configure(parser) -> None:
    parser.add_argument("name", choices=STAGE_ORDER, metavar="NAME", help=f"one of: {', '.join(STAGE_ORDER)}")
    parser.add_argument("demo_dir", metavar="DEMO_DIR", help="folder with xsens.mvnx (or xsens.bvh / demo.bvh) / optitrack.csv / scene.yaml")
    parser.add_argument("--force", action="store_true", help="run even when the artifacts are up to date")
    add_run_options(parser)


def run(args) -> int:
    outcome = run_stage(args.name, args.demo_dir, out_root=args.out, config_file=args.config, sets=args.sets,
                        obstacle_height=args.obstacle_height, force=args.force, wait=args.wait)
    verb = "up to date" if outcome.status == "cached" else f"done in {outcome.manifest['timings']['wall_s']:.2f} s"
    print(f"{args.name}: {verb} -> {outcome.stage_dir}")
    summary = outcome.manifest.get("summary") or {}
    for key, value in sorted(summary.items()):
        text = json.dumps(value, sort_keys=True, default=str)
        print(f"  {key}: {text if len(text) <= 110 else text[:107] + '...'}")
    if summary.get("verdict") == "fail":
        return 1
    return 0
