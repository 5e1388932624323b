"""Orchestration benchmark: `mcplan run` cold and cached, Prefect's overhead, and the sweep's speed-up.

    .venv/bin/python bench/bench_flow.py [--quick]

Overhead is the flow's wall time minus the stages' own compute (the wall
times their manifests record).  The sweep runs the small demo over two
obstacle heights with 1 and then 2 Dask workers (up to --until, postures by
default: the first stage whose cost is per height, not per demo).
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

from flows.env import configure_prefect_env  # noqa: E402

configure_prefect_env(quiet=True)

from flows.pipeline import demo_flow  # noqa: E402
from flows.server import prefect_server  # noqa: E402
from flows.sweep import sweep  # noqa: E402

DEMOS = ("table_climb", "table_climb_small")


def time_flow(demo: str, out: Path) -> tuple[float, float]:
    t0 = time.perf_counter()
    results = demo_flow(demo_dir=str(ROOT / "data" / "raw" / demo), out_root=str(out))
    wall = time.perf_counter() - t0
    compute = sum(r["wall_s"] or 0.0 for r in results if r["status"] == "ran")
    return wall, compute


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the flow on the small demo only")
    parser.add_argument("--until", default="postures", help="last stage of the sweep")
    args = parser.parse_args()
    print(f"{'run':<34} {'wall s':>8} {'stage compute s':>16} {'overhead s':>11}")
    with tempfile.TemporaryDirectory() as tmp:
        for demo in DEMOS[1:] if args.quick else DEMOS:
            out = Path(tmp) / demo
            for label in ("cold", "cached"):
                wall, compute = time_flow(demo, out)
                print(f"{'mcplan run ' + demo + ' (' + label + ')':<34} {wall:8.2f} {compute:16.2f} "
                      f"{wall - compute:11.2f}")
                summary_row(f"flow: mcplan run {demo}, {label}",
                            f"{wall:.1f} s (orchestration {wall - compute:.1f} s)")
        demo = str(ROOT / "data" / "raw" / "table_climb_small")
        walls = {}
        with prefect_server():
            for workers in (1, 2):
                t0 = time.perf_counter()
                sweep([demo], [0.20, 0.25], out_base=str(Path(tmp) / f"sweep{workers}"), workers=workers,
                      until=args.until)
                walls[workers] = time.perf_counter() - t0
                print(f"{f'sweep, 2 heights, {workers} worker(s)':<34} {walls[workers]:8.2f}")
        print(f"sweep speed-up with 2 workers: {walls[1] / walls[2]:.2f}x")
        summary_row(f"sweep, 2 heights through {args.until}: 1 / 2 Dask workers",
                    f"{walls[1]:.1f} / {walls[2]:.1f} s ({walls[1] / walls[2]:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
