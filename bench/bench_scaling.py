"""Cost against demo length: synthetic demos of 10, 20 and 40 s through the recording stages and postures.

    .venv/bin/python bench/bench_scaling.py [--quick] [--durations 10 20 40]

The recording stages (ingest, contacts, retarget) work frame by frame, so their wall time should grow
linearly with the demo's length (the table prints ms per second of recording); postures solves one
posture per contact stage, and every demo has the same 9 stages, so it should not grow.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.summary import row as summary_row  # noqa: E402

from mcplan.errors import McplanError  # noqa: E402
from stages.runner import run_stage  # noqa: E402

STAGES = ("ingest", "contacts", "retarget", "postures")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[10.0, 20.0, 40.0])
    parser.add_argument("--quick", action="store_true", help="recording stages only (no postures)")
    args = parser.parse_args()
    stages = STAGES[:3] if args.quick else STAGES
    header = f"{'demo s':>7} {'synth s':>8} " + " ".join(f"{s + ' s':>11} {'ms/s':>6}" for s in stages)
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        for duration in args.durations:
            demo = Path(tmp) / f"demo_{duration:g}s"
            t0 = time.perf_counter()
            subprocess.run([str(Path(sys.executable).parent / "mcplan"), "synth", "--out", str(demo),
                            "--duration", f"{duration:g}"], check=True, stdout=subprocess.DEVNULL)
            synth_s = time.perf_counter() - t0
            cells = []
            for stage in stages:
                t0 = time.perf_counter()
                try:
                    run_stage(stage, demo, out_root=Path(tmp) / f"out_{duration:g}s")
                    wall = time.perf_counter() - t0
                    cells.append(f"{wall:11.2f} {1000 * wall / duration:6.0f}")
                except McplanError as exc:
                    cells.append(f"{'error':>11} {'':>6}")
                    print(f"  {stage} on the {duration:g} s demo: {exc}", file=sys.stderr)
            print(f"{duration:7.0f} {synth_s:8.1f} " + " ".join(cells), flush=True)
            summary_row(f"demo length {duration:g} s: " + " / ".join(stages),
                        " / ".join(c.split()[0] + " s" for c in cells), "linear")
    return 0


if __name__ == "__main__":
    sys.exit(main())
