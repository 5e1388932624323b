"""Stage retarget: Xsens segment orientations -> COMAN joint trajectories within limits,
contact references scaled to the robot's obstacle, and a posture hint per stage.

Reads ingest's xsens_segments.parquet and contacts' contact_stages.parquet and
contact_points.parquet; writes the artifacts listed in schemas/retarget.py.
The joint map is models/xsens_to_coman.yaml (applied by mapping.py), the
limits are COMAN's (limits.py), the scene scaling is documented in scaling.py.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import schemas.retarget as S
from mcplan.errors import StageError
from schemas import BASE_COLUMNS
from schemas.contacts import CONTACT_POINTS, CONTACT_STAGES
from schemas.ingest import XSENS_SEGMENTS
from stages.retarget.limits import apply_limits
from stages.retarget.mapping import XsensToComan
from stages.retarget.rotations import matrix_to_quat, quat_to_matrix
from stages.retarget.scaling import SceneScaling, human_hip_height, robot_hip_height

CONSUMES = {"ingest": (XSENS_SEGMENTS,), "contacts": (CONTACT_STAGES, CONTACT_POINTS)}  # files read, per upstream stage
RAW_INPUTS = ("scene.yaml",)
PARAM_SECTIONS = ("retarget", "model")


def run(ctx) -> dict:
    from models import load_robot
    params = ctx.params
    robot = load_robot(ctx.section("model"))
    joint_map = XsensToComan.from_robot(robot, params)

    segments_path = ctx.upstream_path("ingest", XSENS_SEGMENTS)
    if not segments_path.is_file():
        raise StageError("retargeting needs the Xsens segment orientations, and ingest wrote none "
                         "(the demo folder has no xsens.mvnx, xsens.bvh or demo.bvh)", stage="retarget", file=segments_path)
    time_s, rotations, pelvis_pos, pelvis_quat = read_segments(segments_path, joint_map.segments)
    exact, within = joint_map.map_within_limits(rotations)
    mapped, within = fill_missing(exact, segments_path), fill_missing(within, segments_path)
    speed = np.minimum(robot.velocity_limit, float(params["max_joint_speed_rps"]))
    joints, report = apply_limits(mapped, time_s, robot.lower, robot.upper, speed, within=within)
    clamp_summary = clamp_report(robot.joint_names, report)
    ctx.write_parquet(coman_joints_table(time_s, robot.joint_names, joints, report.clamped, mapped),
                      S.COMAN_JOINTS, joints=list(robot.joint_names), clamp_report=clamp_summary)

    contact_stages = pd.read_parquet(ctx.upstream_file("contacts", CONTACT_STAGES))
    points = pd.read_parquet(ctx.upstream_file("contacts", CONTACT_POINTS))
    if contact_stages.empty:
        raise StageError("the contacts stage found no contact stage", stage="retarget")
    scaling = scene_scaling(ctx.scene, params, robot, contact_stages, time_s, pelvis_pos)
    refs = contact_refs(points, scaling)
    ctx.write_parquet(pa.Table.from_pandas(refs, schema=S.CONTACT_REFS_SCHEMA, preserve_index=False),
                      S.CONTACT_REFS, scaling=scaling_metadata(scaling))
    hints = posture_hints(contact_stages, time_s, joints, robot.joint_names, params, scaling, pelvis_pos, pelvis_quat)
    ctx.write_parquet(pa.Table.from_pandas(hints, schema=S.posture_hints_schema(robot.joint_names),
                                           preserve_index=False), S.POSTURE_HINTS)

    from stages.retarget.recording import write_mcap
    write_mcap(ctx.out_dir / S.MCAP, robot, time_s, joints, scaling.base_position(pelvis_pos), pelvis_quat,
               refs, ctx.scene["robot"]["obstacle"]["size"], float(params["mcap_rate_hz"]),
               metadata=ctx.metadata())

    worst = max(clamp_summary, key=lambda j: clamp_summary[j]["fraction_clamped"])
    return {"frames": int(len(time_s)), "contact_stages": int(len(contact_stages)), "contact_refs": int(len(refs)),
            "scale": round(scaling.scale, 4),
            "fraction_clamped_any": round(float(report.clamped.any(axis=1).mean()), 4),
            "most_clamped_joint": worst, "most_clamped_fraction": clamp_summary[worst]["fraction_clamped"],
            # per joint that the limits touched: [fraction of samples changed, largest violation (rad)]
            "clamped": {j: [round(r["fraction_clamped"], 4), round(r["max_violation_rad"], 4)]
                        for j, r in clamp_summary.items() if r["fraction_clamped"] > 0}}


# ---------------------------------------------------------------------- inputs
def read_segments(path, segments) -> tuple[np.ndarray, dict, np.ndarray, np.ndarray]:
    """time_s, {segment: (N, 3, 3) rotation}, pelvis positions (N, 3) and quaternions (N, 4)."""
    columns = ["time_s"] + [f"{s}_{c}" for s in segments for c in ("qw", "qx", "qy", "qz")]
    columns += ["Pelvis_x", "Pelvis_y", "Pelvis_z"]
    have = set(pq.read_schema(path).names)
    missing = [c for c in columns if c not in have]
    if missing:
        raise StageError(f"xsens_segments lacks columns {missing[:6]}{' ...' if len(missing) > 6 else ''}",
                         stage="retarget", file=path)
    table = pq.read_table(path, columns=sorted(set(columns)))
    time_s = table.column("time_s").to_numpy()
    if len(time_s) < 2 or np.any(np.diff(time_s) <= 0):
        raise StageError("xsens_segments needs at least two frames with increasing time_s", stage="retarget",
                         file=path)
    quat = {s: np.stack([table.column(f"{s}_{c}").to_numpy() for c in ("qw", "qx", "qy", "qz")], axis=1)
            for s in segments}
    rotations = {s: quat_to_matrix(q) for s, q in quat.items()}
    pelvis = np.stack([table.column(f"Pelvis_{c}").to_numpy() for c in "xyz"], axis=1)
    return time_s, rotations, pelvis, quat["Pelvis"] / np.linalg.norm(quat["Pelvis"], axis=1, keepdims=True)


def fill_missing(q: np.ndarray, path) -> np.ndarray:
    """Frames without orientation (NaN) take the angle interpolated from their neighbours."""
    bad = ~np.isfinite(q)
    if not bad.any():
        return q
    q = q.copy()
    frames = np.arange(len(q))
    for j in range(q.shape[1]):
        ok = ~bad[:, j]
        if not ok.any():
            raise StageError(f"no frame has the orientations joint column {j} needs", stage="retarget", file=path)
        q[bad[:, j], j] = np.interp(frames[bad[:, j]], frames[ok], q[ok, j])
    return q


# ---------------------------------------------------------------------- outputs
def coman_joints_table(time_s, joint_names, joints, clamped, mapped) -> pa.Table:
    data = {"time_s": time_s}
    data.update({n: joints[:, i] for i, n in enumerate(joint_names)})
    data.update({S.clamped_column(n): clamped[:, i] for i, n in enumerate(joint_names)})
    data.update({S.mapped_column(n): mapped[:, i] for i, n in enumerate(joint_names)})
    return pa.Table.from_pydict(data, schema=S.coman_joints_schema(joint_names))


def clamp_report(joint_names, report) -> dict:
    return {n: {"fraction_clamped": round(float(report.clamped[:, i].mean()), 6),
                "fraction_position": round(float(report.position_clamped[:, i].mean()), 6),
                "fraction_velocity": round(float(report.velocity_limited[:, i].mean()), 6),
                "max_violation_rad": round(float(report.max_violation[i]), 6),
                "max_speed_before_rps": round(float(report.max_speed_before[i]), 6)}
            for i, n in enumerate(joint_names)}


def scene_scaling(scene, params, robot, contact_stages, time_s, pelvis_pos) -> SceneScaling:
    first = contact_stages.sort_values("contact_stage").iloc[0]
    mid = 0.5 * (float(first["t_start"]) + float(first["t_end"]))
    anchor = pelvis_pos[int(np.argmin(np.abs(time_s - mid)))]
    scale = robot_hip_height(robot) / human_hip_height(scene["human"]["body_height"], params)
    return SceneScaling(scale=scale, anchor_xy=(float(anchor[0]), float(anchor[1])),
                        start_distance=float(scene["robot"]["start_distance"]),
                        human_size=tuple(float(v) for v in scene["human"]["obstacle"]["size"]),
                        robot_size=tuple(float(v) for v in scene["robot"]["obstacle"]["size"]),
                        edge_margin=float(params["edge_margin_m"]), floor_gap=float(params["floor_gap_m"]))


def scaling_metadata(s: SceneScaling) -> dict:
    return {"scale": s.scale, "anchor_xy": list(s.anchor_xy), "start_distance": s.start_distance,
            "human_size": list(s.human_size), "robot_size": list(s.robot_size), "edge_margin_m": s.edge_margin,
            "floor_gap_m": s.floor_gap}


def contact_refs(points: pd.DataFrame, scaling: SceneScaling) -> pd.DataFrame:
    rows = []
    for row in points.sort_values(["contact_stage", "link"]).itertuples(index=False):
        target, normal = scaling.contact_point(str(row.surface), (row.x, row.y, row.z))
        rows.append({"contact_stage": int(row.contact_stage), "link": str(row.link), "surface": str(row.surface),
                     "x": target[0], "y": target[1], "z": target[2],
                     "nx": normal[0], "ny": normal[1], "nz": normal[2],
                     "human_x": float(row.x), "human_y": float(row.y), "human_z": float(row.z)})
    return pd.DataFrame(rows, columns=S.CONTACT_REFS_SCHEMA.names)


def posture_hints(contact_stages, time_s, joints, joint_names, params, scaling, pelvis_pos,
                  pelvis_quat) -> pd.DataFrame:
    """Per stage the mean retargeted posture over the middle of the stage, and a base pose."""
    fraction = float(params["hint_window_fraction"])
    base_pos = scaling.base_position(pelvis_pos)
    rows = []
    for stage in contact_stages.sort_values("contact_stage").itertuples(index=False):
        t0, t1 = float(stage.t_start), float(stage.t_end)
        mid = 0.5 * (t0 + t1)
        half = 0.5 * fraction * (t1 - t0)
        window = (time_s >= mid - half) & (time_s <= mid + half)
        nearest = int(np.argmin(np.abs(time_s - mid)))
        if not window.any():
            window = np.zeros(len(time_s), bool)
            window[nearest] = True
        position = base_pos[nearest].copy()
        quat = pelvis_quat[nearest]
        if int(stage.contact_stage) == 0:
            position[:2] = (-scaling.start_distance, 0.0)   # COMAN's start, facing +x
            quat = _without_yaw(quat)
        row = {"contact_stage": int(stage.contact_stage), "t_start": t0, "t_end": t1, "t_hint": mid}
        row.update(dict(zip(BASE_COLUMNS, [*position, *quat])))
        row.update(dict(zip(joint_names, joints[window].mean(axis=0))))
        rows.append(row)
    return pd.DataFrame(rows)


def _without_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """The tilt of an orientation with its heading removed (x axis turned back into the x-z plane)."""
    r = quat_to_matrix(np.asarray(quat_wxyz)[None])[0]
    heading = np.arctan2(r[1, 0], r[0, 0])
    c, s = np.cos(-heading), np.sin(-heading)
    unyaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return matrix_to_quat((unyaw @ r)[None])[0]
