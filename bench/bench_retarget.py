"""Benchmark of the retargeting: Xsens segment orientations -> COMAN joints within limits.

    .venv/bin/python bench/bench_retarget.py [--frames N] [--repeat R]

A random but smooth human motion of N frames at 100 Hz (every chain moving,
some limbs beyond COMAN's limits) is mapped, refitted where out of limits,
clamped and velocity-limited.  Prints frames per second for each step
(median over R rounds); the target is ≥ 100,000 frames/s for mapping and
clamping.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.summary import row as summary_row  # noqa: E402

import numpy as np  # noqa: E402

from mcplan.config import load_config  # noqa: E402
from models import load_robot  # noqa: E402
from stages.retarget import rotations as rot  # noqa: E402
from stages.retarget.limits import apply_limits, clamp_positions, rate_limit  # noqa: E402
from stages.retarget.mapping import XsensToComan  # noqa: E402


# a relaxed stance: arms down with the elbows bent 40°, knees bent 30° (angles about x, then z / y)
STANCE = {"RightUpperArm": (np.pi / 2, 0.0), "RightForeArm": (np.pi / 2, 0.7), "LeftUpperArm": (-np.pi / 2, 0.0),
          "LeftForeArm": (-np.pi / 2, -0.7), "RightUpperLeg": (0.0, -0.25), "LeftUpperLeg": (0.0, -0.25),
          "RightLowerLeg": (0.0, 0.25), "LeftLowerLeg": (0.0, 0.25)}


def smooth_rotations(segments, frames: int, rate: float, rng) -> dict:
    """Per segment a rotation wandering smoothly around a relaxed stance
    (sums of slow sines about random axes, up to about 1 rad)."""
    t = np.arange(frames) / rate
    out = {}
    for s in segments:
        about_x, bend = STANCE.get(s, (0.0, 0.0))
        second_axis = [0.0, 0.0, 1.0] if "Arm" in s else [0.0, 1.0, 0.0]
        r = rot.axis_angle([1.0, 0.0, 0.0], np.full(frames, about_x)) @ rot.axis_angle(second_axis,
                                                                                        np.full(frames, bend))
        for _ in range(3):
            axis = rng.normal(size=3)
            amplitude, freq, phase = rng.uniform(0.1, 0.4), rng.uniform(0.05, 0.6), rng.uniform(0, 2 * np.pi)
            r = rot.axis_angle(axis, amplitude * np.sin(2 * np.pi * freq * t + phase)) @ r
        out[s] = r
    return out


def demo_rotations(segments, frames: int):
    """The committed synthetic demo's true segment orientations, repeated up to ``frames`` (None if absent)."""
    path = Path(__file__).resolve().parents[1] / "data" / "raw" / "table_climb" / "truth" / "segments.parquet"
    if not path.is_file():
        return None
    import pandas as pd
    table = pd.read_parquet(path)
    reps = -(-frames // len(table))
    return {s: np.tile(rot.quat_to_matrix(table[[f"{s}_{c}" for c in ("qw", "qx", "qy", "qz")]].to_numpy()),
                       (reps, 1, 1))[:frames] for s in segments}


def timed(fn, repeat: int) -> tuple[float, object]:
    """Median CPU time of ``fn`` (process time: the machine is shared, wall time mostly measures the others)."""
    times, result = [], None
    for _ in range(repeat):
        start = time.process_time()
        result = fn()
        times.append(time.process_time() - start)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    robot = load_robot()
    params = load_config()["retarget"]
    joint_map = XsensToComan.from_robot(robot, params)
    rng = np.random.default_rng(0)
    rate = 100.0
    time_s = np.arange(args.frames) / rate
    speed = np.full(len(robot.joint_names), float(params["max_joint_speed_rps"]))
    motions = {"random smooth motion": smooth_rotations(joint_map.segments, args.frames, rate, rng)}
    demo = demo_rotations(joint_map.segments, args.frames)
    if demo is not None:
        motions["table_climb truth, repeated"] = demo
    for label, rotations in motions.items():
        bench_motion(label, joint_map, robot, rotations, time_s, speed, args.repeat)


def bench_motion(label, joint_map, robot, rotations, time_s, speed, repeat) -> None:
    no_refit = XsensToComan.from_robot(robot, {**joint_map.params, "limb_fit_iterations": 0})
    t_plain, _ = timed(lambda: no_refit.map_within_limits(rotations), repeat)
    t_within, (exact, within) = timed(lambda: joint_map.map_within_limits(rotations), repeat)
    t_clamp, _ = timed(lambda: clamp_positions(exact, robot.lower, robot.upper), repeat)
    t_rate, _ = timed(lambda: rate_limit(within, time_s, speed), repeat)
    t_all, (joints, report) = timed(lambda: apply_limits(exact, time_s, robot.lower, robot.upper, speed,
                                                         within=within), repeat)
    hit = float(report.position_clamped.any(axis=1).mean())
    n = len(time_s)
    rows = [
        ("map without the limb refit (plain clamp only)", t_plain),
        ("map (decomposition + limb refit within limits)", t_within),
        ("position clamp", t_clamp),
        ("map + refit + clamp", t_within + t_clamp),
        ("velocity limiter (time-symmetric)", t_rate),
        ("map + refit + clamp + velocity limit", t_within + t_all),
    ]
    print(f"\n{label}: {n} frames at 100 Hz, {len(robot.joint_names)} joints, "
          f"{100 * hit:.1f} % of frames with a limit hit, median CPU time of {repeat}")
    print(f"{'step':48s} {'CPU ms':>9s} {'frames/s':>12s}")
    for name, seconds in rows:
        print(f"{name:48s} {1e3 * seconds:9.1f} {n / seconds:12,.0f}")
    target = n / (t_within + t_clamp)
    print(f"target >= 100,000 frames/s for mapping and clamping: {'met' if target >= 1e5 else 'NOT met'} "
          f"({target:,.0f})")
    summary_row(f"retarget ({label}): map + refit + clamp", f"{target:,.0f} frames/s", ">= 100,000")


if __name__ == "__main__":
    main()
