"""Hand-made plans in the transitions stage's format, for tests and the benchmark (bench/bench_validate.py).

A plan here is one posture held still: COMAN's home posture (knees bent by
model.home_knee_flexion, soles flat on the floor) standing at ``x`` in front
of the obstacle, written as trajectory.parquet (100 Hz, one stage, phase
"hold") and stage_contacts.parquet (each planned link at the position of its
contact frame, or at a given point).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from helpers.scenes import MINIMAL_SCENE
from mcplan.artifacts import sha256_file, write_json_atomic
from schemas import BASE_COLUMNS
from schemas.transitions import SURFACES
from stages.validate.criteria import SURFACE_NORMALS


def trajectory_table(robot, q: np.ndarray, duration_s: float, contacts: list[str], stage: int = 0,
                     rate_hz: float = 100.0) -> pa.Table:
    """One Pinocchio posture held for ``duration_s`` as a trajectory table."""
    n = int(round(duration_s * rate_hz)) + 1
    pos, quat = robot.base_from_q(q)
    joints = robot.joints_from_q(q)
    base = np.concatenate([pos, quat])
    columns = {"time_s": pa.array(np.arange(n) / rate_hz), "contact_stage": pa.array(np.full(n, stage, np.int32)),
               "phase": pa.array(["hold"] * n), "contacts": pa.array([list(contacts)] * n, pa.list_(pa.string())),
               "moving_link": pa.array([""] * n)}
    columns.update({name: pa.array(np.full(n, base[k])) for k, name in enumerate(BASE_COLUMNS)})
    columns.update({name: pa.array(np.full(n, joints[name])) for name in robot.joint_names})
    columns.update({"clearance_m": pa.array(np.full(n, 0.05)), "stability_margin_n": pa.array(np.full(n, 10.0)),
                    "torque_ratio": pa.array(np.full(n, 0.1))})
    return pa.table(columns)


def stage_contacts_table(robot, q: np.ndarray, surfaces: dict[str, str], points: dict | None = None,
                         stage: int = 0) -> pa.Table:
    """Planned contacts {link: surface} at the contact frames of posture q (or at ``points[link]``)."""
    data = robot.forward(q)
    rows = []
    for link, surface in surfaces.items():
        if surface not in SURFACES:
            raise ValueError(f"unknown surface {surface}")
        point = (points or {}).get(link)
        if point is None:
            point = robot.frame_position(data, robot.contact_links[link].frame)
        normal = SURFACE_NORMALS[SURFACES.index(surface)]
        rows.append({"contact_stage": stage, "link": link, "surface": surface, "x": float(point[0]), "y": float(point[1]),
                     "z": float(point[2]), "nx": float(normal[0]), "ny": float(normal[1]), "nz": float(normal[2])})
    return pa.Table.from_pylist(rows, schema=pa.schema([("contact_stage", pa.int32()), ("link", pa.string()),
                                                        ("surface", pa.string()), *[(c, pa.float64()) for c in
                                                                                    ("x", "y", "z", "nx", "ny", "nz")]]))


def write_plan(folder: Path, trajectory: pa.Table, stage_contacts: pa.Table) -> tuple[Path, Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = folder / "trajectory.parquet", folder / "stage_contacts.parquet"
    pq.write_table(trajectory, paths[0])
    pq.write_table(stage_contacts, paths[1])
    return paths


def standing_plan(folder: Path, robot, x: float = -0.3, duration_s: float = 3.0,
                  extra: dict | None = None, q: np.ndarray | None = None) -> tuple[Path, Path]:
    """COMAN standing on both feet (home posture) at x; ``extra`` adds planned contacts {link: (surface, point)}."""
    q = robot.home_q(x=x) if q is None else q
    surfaces = {"LFoot": "floor", "RFoot": "floor"}
    points = {}
    for link, (surface, point) in (extra or {}).items():
        surfaces[link], points[link] = surface, point
    return write_plan(folder, trajectory_table(robot, q, duration_s, list(surfaces)),
                      stage_contacts_table(robot, q, surfaces, points))


def standing_demo(folder: Path, robot, **plan_kwargs) -> tuple[Path, Path]:
    """(demo, out root): a demo folder with the minimal scene.yaml, and under the out root a transitions stage
    folder (manifest included) holding :func:`standing_plan` ``plan_kwargs``, ready for `validate`."""
    demo = Path(folder) / "demo"
    demo.mkdir()
    (demo / "scene.yaml").write_text(MINIMAL_SCENE)
    out = Path(folder) / "out"
    upstream = out / "robot_h0.250" / "transitions"
    paths = standing_plan(upstream, robot, **plan_kwargs)
    write_json_atomic(upstream / "manifest.json",
                      {"stage": "transitions", "status": "ok", "outputs": {p.name: sha256_file(p) for p in paths}})
    return demo, out


def squat_plan(folder: Path, robot, x: float = -0.3, **squat) -> tuple[Path, Path]:
    """COMAN squatting once on both feet at x (squat_table's ``squat`` arguments), planned on the soles where
    the home posture puts them."""
    q = robot.home_q(x=x)
    return write_plan(folder, squat_table(robot, x=x, **squat),
                      stage_contacts_table(robot, q, {"LFoot": "floor", "RFoot": "floor"}))


def squat_table(robot, x: float = -0.3, duration_s: float = 4.0, knee_min: float = 0.5, knee_max: float = 1.0,
                rate_hz: float = 100.0) -> pa.Table:
    """COMAN squatting once (knee flexion knee_min -> knee_max -> knee_min, cosine profile), soles flat on
    the floor: a moving trajectory with constant contacts {LFoot, RFoot}."""
    n = int(round(duration_s * rate_hz)) + 1
    time_s = np.arange(n) / rate_hz
    knee = knee_min + 0.5 * (knee_max - knee_min) * (1 - np.cos(2 * np.pi * time_s / duration_s))
    tables = []
    for k in knee:
        joints = robot.home_joints()
        for side in "LR":
            joints[f"{side}HipSag"], joints[f"{side}KneeSag"], joints[f"{side}AnkSag"] = -0.5 * k, k, -0.5 * k
        q = robot.q_from_joints((x, 0.0, 0.0), (1, 0, 0, 0), joints)
        data = robot.forward(q)
        q[2] -= min(robot.frame_position(data, f)[2] for f in ("l_sole", "r_sole"))
        tables.append(trajectory_table(robot, q, 0.0, ["LFoot", "RFoot"], rate_hz=rate_hz))
    table = pa.concat_tables(tables)
    return table.set_column(0, "time_s", pa.array(time_s))


def segment_table(robot, q_from: np.ndarray, q_to: np.ndarray, duration_s: float, contacts: list[str],
                  stage: int, phase: str, rate_hz: float = 100.0) -> pa.Table:
    """A motion from q_from to q_to (joints and base interpolated linearly, smoothstep timing), time from 0;
    the last sample is q_to. Concatenate segments with :func:`concat_segments`."""
    n = max(int(round(duration_s * rate_hz)), 1)
    s = np.arange(1, n + 1) / n
    s = s * s * (3 - 2 * s)  # zero velocity at both ends
    rows = [trajectory_table(robot, (1 - a) * q_from + a * q_to, 0.0, contacts, stage, rate_hz) for a in s]
    table = pa.concat_tables(rows)
    return table.set_column(0, "time_s", pa.array(np.arange(1, n + 1) / rate_hz)).set_column(
        table.column_names.index("phase"), "phase", pa.array([phase] * n))


def concat_segments(first: pa.Table, *segments: pa.Table) -> pa.Table:
    """Chain a held posture and motion segments on one time axis (each segment's times follow the last)."""
    tables, end = [first], float(first.column("time_s").to_numpy()[-1])
    for segment in segments:
        times = segment.column("time_s").to_numpy() + end
        tables.append(segment.set_column(0, "time_s", pa.array(times)))
        end = float(times[-1])
    return pa.concat_tables(tables)
