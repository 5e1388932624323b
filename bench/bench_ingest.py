"""Ingest throughput and peak memory on a large MVNX (60 s at 240 Hz), BVH and Motive CSV.

    .venv/bin/python bench/bench_ingest.py [--seconds 60] [--rate 240] [--synth]

The MVNX is built by repeating the normal frames of the real export in
../shared/realdata (renumbered, frameRate set to --rate), or, with --synth,
written by `mcplan synth`.  The BVH repeats the real SFU crawl's motion rows
(Frame Time set to 1 / --rate; skipped when the file is absent).  The Motive CSV has 16 markers at the same rate, in
millimetres, with blank cells.  Each file is read once for the time (wall and
CPU: on a shared machine the CPU time is the steadier number; no memory
tracing) and once under tracemalloc for the peak of Python allocations; the
process's maximum RSS is printed too.  Prints a table.
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.summary import row as summary_row  # noqa: E402
sys.path.insert(0, str(ROOT / "tests"))

from stages.ingest.bvh import read_bvh  # noqa: E402
from stages.ingest.motive import read_motive_csv  # noqa: E402
from stages.ingest.mvnx import read_mvnx  # noqa: E402

REAL_MVNX = ROOT.parent / "shared" / "realdata" / "mvnx" / "blender-mvnx-io_test_mocap.mvnx"
REAL_BVH = ROOT.parent / "shared" / "realdata" / "bvh" / "sfu_0007_Crawling001.bvh"


def mvnx_from_realdata(path: Path, seconds: float, rate: float) -> Path:
    text = REAL_MVNX.read_text()
    head, rest = text.split("<frames", 1)
    frames_open, body = rest.split(">", 1)
    body, tail = body.split("</frames>", 1)
    normal = re.findall(r"[ \t]*<frame [^>]*type=\"normal\">.*?</frame>\n", body, re.S)
    calibration = body[: body.index(normal[0])]
    head = head.replace('frameRate="60"', f'frameRate="{rate:g}"')
    n = int(round(seconds * rate))
    with open(path, "w") as fh:
        fh.write(head + "<frames" + frames_open + ">" + calibration)
        for k in range(n):
            fh.write(re.sub(r'index="\d+"', f'index="{k}"', normal[k % len(normal)], count=1))
        fh.write("</frames>" + tail)
    return path


def mvnx_from_synth(folder: Path, seconds: float, rate: float) -> Path:
    cmd = [str(ROOT / ".venv" / "bin" / "mcplan"), "synth", "--out", str(folder / "synth"), "--duration", str(seconds),
           "--rate-xsens", str(rate)]
    subprocess.run(cmd, check=True, cwd=ROOT)
    return folder / "synth" / "xsens.mvnx"


def bvh_from_realdata(path: Path, seconds: float, rate: float) -> Path:
    lines = REAL_BVH.read_text().splitlines()
    motion = lines.index("MOTION")
    rows = [line for line in lines[motion + 3:] if line.strip()]
    n = int(round(seconds * rate))
    with open(path, "w") as fh:
        fh.write("\n".join(lines[: motion + 1] + [f"Frames: {n}", f"Frame Time: {1.0 / rate:.6f}"]) + "\n")
        for k in range(n):
            fh.write(rows[k % len(rows)] + "\n")
    return path


def motive_csv(path: Path, seconds: float, rate: float, markers: int = 16) -> Path:
    from helpers.ingest_files import marker_columns, write_motive
    n = int(round(seconds * rate))
    rng = np.random.default_rng(0)
    data = np.cumsum(rng.normal(0, 1.0, (n, 3 * markers)), axis=0) + 1000.0
    data[rng.random(data.shape) < 0.02] = np.nan
    write_motive(path, marker_columns([f"M{i:02d}" for i in range(markers)]), data, rate=rate)
    return path


def measure(label: str, path: Path, reader) -> dict:
    size_mb = path.stat().st_size / 1e6
    t0, c0 = time.perf_counter(), time.process_time()
    result = reader(path)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tracemalloc.start()
    reader(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    frames = result.n_frames
    return {"file": label, "size_mb": size_mb, "frames": frames, "seconds": wall, "cpu_s": cpu,
            "mb_per_s": size_mb / wall, "mb_per_cpu_s": size_mb / cpu, "frames_per_s": frames / wall,
            "peak_mb": peak / 1e6}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=240.0)
    parser.add_argument("--synth", action="store_true", help="make the MVNX with `mcplan synth`")
    args = parser.parse_args()
    if not args.synth and not REAL_MVNX.is_file():
        print(f"missing {REAL_MVNX}; use --synth", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        mvnx = (mvnx_from_synth(tmp, args.seconds, args.rate) if args.synth
                else mvnx_from_realdata(tmp / "big.mvnx", args.seconds, args.rate))
        csv = motive_csv(tmp / "big.csv", args.seconds, args.rate)
        rows.append(measure(f"MVNX {args.seconds:g} s @ {args.rate:g} Hz, all streams", mvnx, read_mvnx))
        rows.append(measure("MVNX, stage streams only", mvnx,
                            lambda p: read_mvnx(p, streams=("orientation", "position", "jointAngle",
                                                            "centerOfMass", "footContacts"))))
        rows.append(measure(f"Motive CSV {args.seconds:g} s @ {args.rate:g} Hz, 16 markers", csv, read_motive_csv))
        if REAL_BVH.is_file():
            bvh = bvh_from_realdata(tmp / "big.bvh", args.seconds, args.rate)
            rows.append(measure(f"BVH {args.seconds:g} s @ {args.rate:g} Hz, SFU skeleton", bvh, read_bvh))
    header = (f"{'file':<44} {'MB':>7} {'frames':>7} {'wall s':>7} {'cpu s':>7} {'MB/s':>7} {'MB/cpu-s':>9} "
              f"{'frames/s':>9} {'peak MB':>8}")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['file']:<44} {r['size_mb']:7.1f} {r['frames']:7d} {r['seconds']:7.2f} {r['cpu_s']:7.2f} "
              f"{r['mb_per_s']:7.1f} {r['mb_per_cpu_s']:9.1f} {r['frames_per_s']:9.0f} {r['peak_mb']:8.1f}")
    print(f"max RSS of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    for r in rows:
        summary_row(f"ingest: {r['file']}", f"{r['mb_per_s']:.0f} MB/s, peak {r['peak_mb']:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
