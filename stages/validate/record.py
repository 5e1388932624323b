"""The validate stage's recordings: sim.parquet (the log as a table) and sim.mcap (for Foxglove).

sim.mcap shows the simulated robot as its MuJoCo bodies: one FrameTransforms
message per sample (world -> every body), the robot's shapes once as
frame-locked primitives on those body frames (a capsule = a cylinder and two
spheres), the floor and obstacle, and per sample the contact points with an
arrow along the push on the robot whose length is proportional to the
normal force (one point and arrow per touching shape and surface: the centre
of pressure and the total normal force).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa

from mcplan.mcap_io import FoxgloveMcapWriter, color, frame_transforms_json, joint_states_json, pose, stamp, vec3
from schemas import BASE_COLUMNS
from schemas.validate import (FORCE_COLUMNS, FRICTION_COLUMNS, SLIDE_COLUMNS, TOPIC_CONTACTS, TOPIC_JOINTS,
                              TOPIC_SCENE, TOPIC_TRANSFORMS, TRACK_COLUMNS, WORLD_FRAME)
from stages.validate.simulate import SimLog

ROBOT_COLOR = color(0.55, 0.6, 0.7, 0.9)
CONTACT_COLOR = color(0.9, 0.15, 0.1, 1.0)


def sim_table(log: SimLog, series: dict, robot, joint_names: list[str]) -> pa.Table:
    link_shapes = log.link_shapes(robot)
    link_force = log.shape_force[:, link_shapes, :].sum(axis=2)
    columns = {"time_s": pa.array(np.round(log.time_s, 9)),
               "segment": pa.array(np.where(log.final_hold, "final_hold", "plan")),
               "contact_stage": pa.array(series["contact_stage"].astype(np.int32))}
    base = np.hstack([log.base_pos, log.base_quat])
    columns.update({name: pa.array(base[:, k]) for k, name in enumerate(BASE_COLUMNS)})
    columns.update({name: pa.array(log.joints[:, j]) for j, name in enumerate(joint_names)})
    columns.update({name: pa.array(link_force[:, i]) for i, name in enumerate(FORCE_COLUMNS)})
    columns.update({name: pa.array(series["track"][:, i]) for i, name in enumerate(TRACK_COLUMNS)})
    slide_speed = np.linalg.norm(log.slide_velocity[:, link_shapes], axis=2)
    columns.update({name: pa.array(slide_speed[:, i]) for i, name in enumerate(SLIDE_COLUMNS)})
    friction = np.linalg.norm(log.friction_force[:, link_shapes], axis=2)
    columns.update({name: pa.array(friction[:, i]) for i, name in enumerate(FRICTION_COLUMNS)})
    columns.update({"base_error_m": pa.array(series["base_error_m"]),
                    "base_angle_deg": pa.array(series["base_angle_deg"]),
                    "penetration_m": pa.array(log.penetration),
                    "torque_ratio": pa.array(series["torque_ratio"])})
    return pa.table(columns)


# ------------------------------------------------------------------ MCAP

def _rotate(quat_wxyz, vector) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(vector, float), np.asarray(quat_wxyz, float))
    return out


def _quat_x_to(direction) -> tuple:
    """Shortest rotation (w,x,y,z) taking +x onto ``direction`` (Foxglove arrows point along +x)."""
    dx, dy, dz = (float(v) for v in direction)
    norm = math.sqrt(dx * dx + dy * dy + dz * dz) or 1.0
    dx, dy, dz = dx / norm, dy / norm, dz / norm
    w = 1.0 + dx
    if w < 1e-9:
        return (0.0, 0.0, 0.0, 1.0)  # opposite: half turn about z
    # q = (1 + x.d, x × d) normalised, with x × d = (0, -dz, dy)
    scale = 1.0 / math.sqrt(w * w + dz * dz + dy * dy)
    return (round(w * scale, 6), 0.0, round(-dz * scale, 6), round(dy * scale, 6))


def _shape_primitives(model, geom: int) -> dict:
    """Foxglove primitives of one MuJoCo geom, in its body's frame."""
    pos, quat, size = model.geom_pos[geom], model.geom_quat[geom], model.geom_size[geom]
    kind = model.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        radius, half = float(size[0]), float(size[1])
        ends = [pos + _rotate(quat, (0, 0, s * half)) for s in (-1, 1)]
        return {"cylinders": [{"pose": pose(pos, quat), "size": vec3((2 * radius, 2 * radius, 2 * half)),
                               "bottom_scale": 1.0, "top_scale": 1.0, "color": ROBOT_COLOR}],
                "spheres": [{"pose": pose(p), "size": vec3((2 * radius,) * 3), "color": ROBOT_COLOR} for p in ends]}
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return {"cubes": [{"pose": pose(pos, quat), "size": vec3(2 * size), "color": ROBOT_COLOR}]}
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return {"spheres": [{"pose": pose(pos), "size": vec3((2 * size[0],) * 3), "color": ROBOT_COLOR}]}
    return {}


def _scene_entities(scene, obstacle_size) -> list[dict]:
    model = scene.model
    entities = [{"timestamp": stamp(0), "frame_id": WORLD_FRAME, "id": "floor", "frame_locked": False,
                 "cubes": [{"pose": pose((0, 0, -0.005)), "size": vec3((4.0, 4.0, 0.01)),
                            "color": color(0.8, 0.8, 0.8, 1.0)}]}]
    if obstacle_size is not None:
        depth, width, height = obstacle_size
        entities.append({"timestamp": stamp(0), "frame_id": WORLD_FRAME, "id": "obstacle", "frame_locked": False,
                         "cubes": [{"pose": pose((depth / 2, 0, height / 2)), "size": vec3(obstacle_size),
                                    "color": color(0.6, 0.45, 0.3, 1.0)}]})
    by_body: dict[str, dict] = {}
    for geom in sorted(scene.geom_index.values()):
        body = model.body(model.geom_bodyid[geom]).name
        entity = by_body.setdefault(body, {"timestamp": stamp(0), "frame_id": body, "id": f"robot/{body}",
                                           "frame_locked": True})
        for key, items in _shape_primitives(model, geom).items():
            entity.setdefault(key, []).extend(items)
    return entities + [by_body[name] for name in sorted(by_body)]


def _contact_entity(t: float, points: list, arrow_m_per_n: float) -> dict:
    spheres, arrows = [], []
    for point, push, force in points:
        point = np.round(point, 5)
        spheres.append({"pose": pose(point), "size": vec3((0.015,) * 3), "color": CONTACT_COLOR})
        if force > 0:
            arrows.append({"pose": pose(point, _quat_x_to(push)), "shaft_length": round(force * arrow_m_per_n, 5),
                           "shaft_diameter": 0.006, "head_length": 0.02, "head_diameter": 0.015,
                           "color": CONTACT_COLOR})
    return {"timestamp": stamp(t), "frame_id": WORLD_FRAME, "id": "contacts", "frame_locked": False,
            "spheres": spheres, "arrows": arrows}


def write_sim_mcap(path: Path, log: SimLog, scene, joint_names: list[str], params: dict, obstacle_size,
                   metadata: dict) -> None:
    arrow = float(params["force_arrow_m_per_n"])
    with FoxgloveMcapWriter(path, metadata=metadata) as writer:
        writer.write(TOPIC_SCENE, "foxglove.SceneUpdate", 0.0,
                     {"deletions": [], "entities": _scene_entities(scene, obstacle_size)})
        for t, xpos, xquat, points, joints, velocities, torques in log.frames:
            poses = np.concatenate([xpos, xquat[:, [1, 2, 3, 0]]], axis=1).tolist()  # Foxglove: x, y, z, w
            writer.write_json_text(TOPIC_TRANSFORMS, "foxglove.FrameTransforms", t,
                                   frame_transforms_json(t, WORLD_FRAME, log.body_names, poses))
            writer.write_json_text(TOPIC_JOINTS, "foxglove.JointStates", t, joint_states_json(
                t, joint_names, joints.tolist(), velocities.tolist(), torques.tolist()))
            writer.write(TOPIC_CONTACTS, "foxglove.SceneUpdate", t,
                         {"deletions": [], "entities": [_contact_entity(t, points, arrow)]})
