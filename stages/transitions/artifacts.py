"""The stage's artifacts: trajectory.parquet, stage_contacts.parquet, transitions.parquet, trajectory.mcap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pyarrow as pa

from mcplan.mcap_io import FoxgloveMcapWriter, color, frame_transform, pose, stamp, vec3
from models.layout import joint_q_slice
from schemas import BASE_COLUMNS
from schemas.transitions import (PHASES, TOPIC_CONTACTS, TOPIC_JOINTS, TOPIC_LINKS, TOPIC_SCENE,
                                 WORLD_FRAME)
from stages.transitions.geometry import SURFACE_NORMALS

_links = pa.list_(pa.string())


def _finite_or_nan(values: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(values), values, np.nan)


def trajectory_table(robot, motion) -> pa.Table:
    q = motion.q
    base = np.column_stack([q[:, :3], q[:, 6], q[:, 3], q[:, 4], q[:, 5]])  # w, x, y, z
    m = motion.metrics
    columns = {"time_s": pa.array(motion.time_s), "contact_stage": pa.array(motion.contact_stage, pa.int32()),
               "phase": pa.array(motion.phase, pa.string()),
               "contacts": pa.array([list(c) for c in motion.contacts], _links),
               "moving_link": pa.array(motion.moving_link, pa.string())}
    columns.update({name: pa.array(base[:, k]) for k, name in enumerate(BASE_COLUMNS)})
    columns.update({name: pa.array(q[:, robot.q_index[name]]) for name in robot.joint_names})
    columns.update({"clearance_m": pa.array(m.clearance_m), "stability_margin_n": pa.array(m.stability_margin_n),
                    "torque_ratio": pa.array(m.torque_ratio), "transition": pa.array(motion.transition, pa.string()),
                    "limb_clearance_m": pa.array(_finite_or_nan(m.limb_clearance_m)),
                    "self_distance_m": pa.array(m.self_distance_m), "support_drift_m": pa.array(m.drift_m)})
    return pa.table(columns)


def stage_contacts_table(robot, specs) -> pa.Table:
    """Every stage's planned contacts at the contact frames of its stage posture."""
    rows = []
    for spec in specs:
        data = robot.forward(spec.q)
        for link in spec.contacts:
            point = data.oMf[robot.contact_links[link].frame_id].translation
            surface = spec.surfaces[link]
            normal = SURFACE_NORMALS[surface]
            rows.append({"contact_stage": spec.stage, "link": link, "surface": surface, "x": float(point[0]),
                         "y": float(point[1]), "z": float(point[2]), "nx": normal[0], "ny": normal[1],
                         "nz": normal[2]})
    schema = pa.schema([("contact_stage", pa.int32()), ("link", pa.string()), ("surface", pa.string()),
                        *[(c, pa.float64()) for c in ("x", "y", "z", "nx", "ny", "nz")]])
    return pa.Table.from_pylist(rows, schema=schema)


def summary_table(robot, motion, specs, rate_hz: float) -> pa.Table:
    m = motion.metrics
    transitions = np.array(motion.transition, dtype=object)
    phases = np.array(motion.phase, dtype=object)
    speed = np.r_[0.0, np.abs(np.diff(motion.q[:, joint_q_slice(robot.model)], axis=0)).max(axis=1) * rate_hz]
    rows = []
    for before, after in zip(specs[:-1], specs[1:]):
        name = f"C{before.stage}->C{after.stage}"
        rows_of = transitions == name
        row = {"transition": name, "contact_stage": after.stage, "added": after.added, "removed": after.removed}
        for phase in PHASES:
            row[f"{phase}_s"] = float(np.sum(rows_of & (phases == phase)) / rate_hz)
        row["duration_s"] = float(rows_of.sum() / rate_hz)
        limb = m.limb_clearance_m[rows_of]
        row.update(min_clearance_m=float(m.clearance_m[rows_of].min()),
                   min_limb_clearance_m=float(limb[np.isfinite(limb)].min()) if np.isfinite(limb).any() else np.nan,
                   min_self_distance_m=float(m.self_distance_m[rows_of].min()),
                   min_margin_n=float(m.stability_margin_n[rows_of].min()),
                   max_torque_ratio=float(m.torque_ratio[rows_of].max()),
                   max_support_drift_m=float(m.drift_m[rows_of].max()),
                   max_joint_speed_rps=float(speed[rows_of].max()))
        rows.append(row)
    schema = pa.schema([("transition", pa.string()), ("contact_stage", pa.int32()),
                        ("added", _links), ("removed", _links),
                        *[(f"{p}_s", pa.float64()) for p in PHASES], ("duration_s", pa.float64()),
                        *[(k, pa.float64()) for k in ("min_clearance_m", "min_limb_clearance_m",
                                                      "min_self_distance_m", "min_margin_n", "max_torque_ratio",
                                                      "max_support_drift_m", "max_joint_speed_rps")]])
    return pa.Table.from_pylist(rows, schema=schema)


# ------------------------------------------------------------------ MCAP

ROBOT_COLOR = color(0.55, 0.6, 0.7, 0.9)
CONTACT_COLOR = color(0.9, 0.15, 0.1, 1.0)
MOVING_COLOR = color(0.1, 0.4, 0.95, 1.0)


def _link_frames(robot) -> dict[int, str]:
    """Pinocchio joint id -> the URDF link it moves (the frame name in the recording)."""
    return {robot.model.getJointId(joint): link for joint, link in robot.joint_links.items()}


def _shape_entities(robot) -> list[dict]:
    frames = _link_frames(robot)
    by_frame: dict[str, dict] = {}
    for shape in robot.shapes:
        frame = frames[shape.parent_joint]
        entity = by_frame.setdefault(frame, {"timestamp": stamp(0), "frame_id": frame, "id": f"robot/{frame}",
                                             "frame_locked": True})
        placement = shape.placement
        quat = pin.Quaternion(placement.rotation)
        wxyz = (quat.w, quat.x, quat.y, quat.z)
        if shape.kind == "capsule":
            ends = [placement.act(np.array([0.0, 0.0, s * shape.length / 2])) for s in (-1, 1)]
            entity.setdefault("cylinders", []).append(
                {"pose": pose(placement.translation, wxyz), "size": vec3((2 * shape.radius,) * 2 + (shape.length,)),
                 "bottom_scale": 1.0, "top_scale": 1.0, "color": ROBOT_COLOR})
            entity.setdefault("spheres", []).extend(
                {"pose": pose(p), "size": vec3((2 * shape.radius,) * 3), "color": ROBOT_COLOR} for p in ends)
        else:
            entity.setdefault("cubes", []).append({"pose": pose(placement.translation, wxyz),
                                                   "size": vec3(shape.size), "color": ROBOT_COLOR})
    return [by_frame[name] for name in sorted(by_frame)]


def _scene(robot, obstacle_size) -> dict:
    depth, width, height = obstacle_size
    entities = [{"timestamp": stamp(0), "frame_id": WORLD_FRAME, "id": "floor", "frame_locked": False,
                 "cubes": [{"pose": pose((0, 0, -0.005)), "size": vec3((4.0, 4.0, 0.01)),
                            "color": color(0.8, 0.8, 0.8, 1.0)}]},
                {"timestamp": stamp(0), "frame_id": WORLD_FRAME, "id": "obstacle", "frame_locked": False,
                 "cubes": [{"pose": pose((depth / 2, 0, height / 2)), "size": vec3(obstacle_size),
                            "color": color(0.6, 0.45, 0.3, 1.0)}]}]
    return {"deletions": [], "entities": entities + _shape_entities(robot)}


def write_mcap(path: Path, robot, motion, obstacle_size, rate_hz: float, metadata: dict) -> int:
    """trajectory.mcap at ``rate_hz`` (every sample at or above the plan's rate); returns the frames written."""
    step = max(int(round((1.0 / (motion.time_s[1] - motion.time_s[0])) / rate_hz)), 1) if len(motion.time_s) > 1 else 1
    frames = _link_frames(robot)
    data = robot.create_data()
    written = 0
    with FoxgloveMcapWriter(path, metadata=metadata) as writer:
        writer.write(TOPIC_SCENE, "foxglove.SceneUpdate", 0.0, _scene(robot, obstacle_size))
        for k in range(0, len(motion.time_s), step):
            t, q = float(motion.time_s[k]), motion.q[k]
            robot.forward(q, data)
            transforms = []
            for joint_id, frame in sorted(frames.items()):
                placement = data.oMi[joint_id]
                quat = pin.Quaternion(placement.rotation)
                transforms.append(frame_transform(t, WORLD_FRAME, frame, np.round(placement.translation, 5),
                                                  np.round((quat.w, quat.x, quat.y, quat.z), 6)))
            writer.write(TOPIC_LINKS, "foxglove.FrameTransforms", t, {"transforms": transforms})
            spheres = [{"pose": pose(np.round(data.oMf[robot.contact_links[link].frame_id].translation, 5)),
                        "size": vec3((0.03,) * 3), "color": CONTACT_COLOR} for link in motion.contacts[k]]
            if motion.moving_link[k]:
                for link in motion.moving_link[k].split(","):
                    spheres.append({"pose": pose(np.round(data.oMf[robot.contact_links[link].frame_id].translation, 5)),
                                    "size": vec3((0.03,) * 3), "color": MOVING_COLOR})
            label = f"C{int(motion.contact_stage[k])} {motion.phase[k]}" + (f" {motion.moving_link[k]}"
                                                                     if motion.moving_link[k] else "")
            writer.write(TOPIC_CONTACTS, "foxglove.SceneUpdate", t, {"deletions": [], "entities": [
                {"timestamp": stamp(t), "frame_id": WORLD_FRAME, "id": "contacts", "frame_locked": False,
                 "spheres": spheres,
                 "texts": [{"pose": pose((-0.6, 0.0, 1.2)), "billboard": True, "font_size": 24.0,
                            "scale_invariant": True, "color": color(1, 1, 1, 1), "text": label}]}]})
            writer.write(TOPIC_JOINTS, "foxglove.JointStates", t, {"timestamp": stamp(t), "joints": [
                {"name": name, "position": round(float(q[robot.q_index[name]]), 6)} for name in robot.joint_names]})
            written += 1
    return written
