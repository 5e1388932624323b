"""Every benchmark of the project, one after the other, then the end-to-end timings.

    make bench        (or: .venv/bin/python bench/run.py [--quick])

Each bench/bench_*.py prints its own table; this runner adds the pipeline's
end-to-end wall time and peak memory per stage and sample demo, cold (fresh
output folder) and cached (a second run with nothing changed), one `mcplan
stage` process each, and closes with one summary table of the headline
numbers (the rows the benchmarks mark with bench/summary.py).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.summary import parse  # noqa: E402
from stages.runner import available_stages  # noqa: E402

DEMOS = ("table_climb", "table_climb_small")


def run_benchmarks(quick: bool) -> list[tuple[str, str, str]]:
    """Every bench_*.py, its output echoed; returns the summary rows they print (bench/summary.py)."""
    rows = []
    for script in sorted((ROOT / "bench").glob("bench_*.py")):
        print(f"\n## {script.stem}\n", flush=True)
        args = [sys.executable, str(script)] + (["--quick"] if quick and "--quick" in script.read_text() else [])
        process = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        for line in process.stdout:
            parsed = parse(line)
            if parsed:
                rows.append(parsed)
            else:
                print(line, end="", flush=True)
        if process.wait() != 0:
            print(f"({script.name} exited with status {process.returncode})")
    return rows


def run_measured(args: list[str]) -> tuple[int, float, float]:
    """(exit status, wall s, peak resident memory MB) of one child process."""
    t0 = time.perf_counter()
    # the child's errors go to the terminal: a pipe nobody reads would block it once full
    process = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - t0
    process.returncode = os.waitstatus_to_exitcode(status)
    return process.returncode, wall, usage.ru_maxrss / 1024.0


def end_to_end() -> list[tuple[str, str, str]]:
    """Every stage on each sample demo as `mcplan stage` (one process each, so the peak memory is the
    stage's own): cold, then cached."""
    stages = available_stages()
    mcplan = str(Path(sys.executable).parent / "mcplan")
    rows = []
    print(f"\n## end to end ({' -> '.join(stages)}), one `mcplan stage` process each\n")
    print(f"{'demo':<20} {'stage':<12} {'cold s':>8} {'peak MB':>8} {'cached s':>9}")
    for demo in DEMOS:
        demo_dir = ROOT / "data" / "raw" / demo
        with tempfile.TemporaryDirectory() as out:
            totals = [0.0, 0.0]
            for name in stages:
                command = [mcplan, "stage", name, str(demo_dir), "--out", out]
                status, cold, peak = run_measured(command)
                if status not in (0, 1):  # 1: validate's fail verdict, still a complete run
                    print(f"{demo:<20} {name:<12} failed (exit {status})")
                    break
                _, cached, _ = run_measured(command)
                totals = [totals[0] + cold, totals[1] + cached]
                print(f"{demo:<20} {name:<12} {cold:>8.2f} {peak:>8.0f} {cached:>9.2f}")
                rows.append((f"end to end, {demo}: {name} (cold / cached, process start included)",
                             f"{cold:.1f} / {cached:.1f} s, peak {peak:.0f} MB", ""))
            print(f"{demo:<20} {'total':<12} {totals[0]:>8.2f} {'':>8} {totals[1]:>9.2f}")
    return rows


def print_summary(rows: list[tuple[str, str, str]]) -> None:
    print("\n## summary\n")
    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  {'measured':<44}  target")
    print(f"{'-' * width}  {'-' * 44}  {'-' * 12}")
    for what, measured, target in rows:
        print(f"{what:<{width}}  {measured:<44}  {target}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs where a benchmark offers them")
    args = parser.parse_args()
    print(f"# mcplan benchmarks — {date.today().isoformat()}, {platform.node()}, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}")
    rows = run_benchmarks(args.quick)
    rows += end_to_end()
    print_summary(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
