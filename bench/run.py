"""Every benchmark of the project, one after the other, then the end-to-end timings.

    make bench        (or: .venv/bin/python bench/run.py [--quick])

Each bench/bench_*.py prints its own table; this runner adds the pipeline's
end-to-end wall time per sample demo, cold (fresh output folder) and cached
(a second run with nothing changed), through the same runner the flow uses.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mcplan.errors import McplanError  # noqa: E402
from stages.runner import available_stages, run_stage  # noqa: E402

DEMOS = ("table_climb", "table_climb_small")


def run_benchmarks(quick: bool) -> None:
    for script in sorted((ROOT / "bench").glob("bench_*.py")):
        print(f"\n## {script.stem}\n", flush=True)
        args = [sys.executable, str(script)] + (["--quick"] if quick and "--quick" in script.read_text() else [])
        result = subprocess.run(args, cwd=ROOT)
        if result.returncode != 0:
            print(f"({script.name} exited with status {result.returncode})")


def end_to_end() -> None:
    stages = available_stages()
    print(f"\n## end to end ({' -> '.join(stages)})\n")
    print(f"{'demo':<20} {'stage':<12} {'cold s':>8} {'cached s':>9}")
    for demo in DEMOS:
        demo_dir = ROOT / "data" / "raw" / demo
        with tempfile.TemporaryDirectory() as out:
            totals = [0.0, 0.0]
            for name in stages:
                times = []
                try:
                    for _ in range(2):
                        t0 = time.perf_counter()
                        run_stage(name, demo_dir, out_root=out)
                        times.append(time.perf_counter() - t0)
                except McplanError as exc:
                    print(f"{demo:<20} {name:<12} failed: {exc}")
                    break
                totals = [totals[0] + times[0], totals[1] + times[1]]
                print(f"{demo:<20} {name:<12} {times[0]:>8.2f} {times[1]:>9.3f}")
            print(f"{demo:<20} {'total':<12} {totals[0]:>8.2f} {totals[1]:>9.3f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs where a benchmark offers them")
    args = parser.parse_args()
    print(f"# mcplan benchmarks — {date.today().isoformat()}, {platform.node()}, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}")
    run_benchmarks(args.quick)
    end_to_end()
    return 0


if __name__ == "__main__":
    sys.exit(main())
