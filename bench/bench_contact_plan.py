"""The robot's contact plan: search time and candidate solves per demo and robot obstacle height.

    .venv/bin/python bench/bench_contact_plan.py [--demos table_climb,table_climb_small] [--heights 0.20,0.25,0.31]

Each demo's upstream stages run once per height (through the runner, into a temporary folder);
then the postures stage runs (the search and the stage postures of the plan it accepts).  The table
gives, per demo and height: the outcome (the plan's edits, or the one-line reason nothing holds),
the candidates evaluated, the IK solves of the accepted plan's stages, and the stage's wall time.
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

from mcplan.errors import StageError  # noqa: E402
from stages.runner import run_stage  # noqa: E402


def measure(demo_dir: Path, out: Path, height: float) -> dict:
    for stage in ("ingest", "contacts", "retarget"):
        run_stage(stage, demo_dir, out_root=out, obstacle_height=height)
    start = time.perf_counter()
    try:
        summary = run_stage("postures", demo_dir, out_root=out, obstacle_height=height).manifest["summary"]
    except StageError as error:
        return {"outcome": f"exit 2: {error}", "candidates": "-", "solves": "-", "wall": time.perf_counter() - start}
    plan = summary["contact_plan"]
    edits = "; ".join(line.split(":")[0] for line in plan["edits"]) or "literal"
    return {"outcome": f"{edits} (margin {summary['min_margin_n']:.0f} N)", "candidates": plan["candidates"],
            "solves": summary["solves"], "wall": time.perf_counter() - start}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", default="table_climb,table_climb_small")
    parser.add_argument("--heights", default="0.20,0.25,0.31")
    args = parser.parse_args(argv)
    heights = [float(h) for h in args.heights.split(",")]
    print("| demo | height (m) | contact plan | candidates | solves | postures wall (s) |")
    print("|---|---|---|---|---|---|")
    walls = {}
    for demo in args.demos.split(","):
        demo_dir = Path(demo) if Path(demo).is_dir() else ROOT / "data" / "raw" / demo
        with tempfile.TemporaryDirectory() as tmp:
            for height in heights:
                m = measure(demo_dir, Path(tmp) / "out", height)
                walls[(demo_dir.name, height)] = m["wall"]
                print(f"| {demo_dir.name} | {height:.2f} | {m['outcome'][:160]} | {m['candidates']} | {m['solves']} "
                      f"| {m['wall']:.1f} |", flush=True)
    worst = max(walls.values())
    at_025 = [w for (_, h), w in walls.items() if abs(h - 0.25) < 1e-9]
    summary_row("contact plan search + postures, slowest demo-height", f"{worst:.0f} s", "≤ 60 s")
    if at_025:
        summary_row("contact plan search + postures at 0.25 m", f"{max(at_025):.0f} s", "≤ 30 s")


if __name__ == "__main__":
    main()
