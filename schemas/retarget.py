"""Artifacts of the retarget stage (data/processed/<demo>/robot_h<H>/retarget/).

coman_joints.parquet — one row per Xsens frame (none dropped):
    time_s               float64  the Xsens clock, as in xsens_segments.parquet (s)
    <joint>              float64  the 23 COMAN joints named as in the URDF (rad), within
                                  position limits and the velocity limit
    <joint>_clamped      bool     the output differs from the mapped angle (position clamp
                                  or velocity limiter)
    <joint>_mapped       float64  the angle the joint map gave before any limit (rad)
  Metadata: joints (order), clamp report per joint {fraction_clamped, fraction_position,
  fraction_velocity, max_violation_rad, max_speed_before_rps}.

posture_hints.parquet — one row per contact stage:
    contact_stage int32, t_start, t_end, t_hint (s, the middle of the contact stage)
    base_x .. base_qz    COMAN base (Waist) pose in the robot obstacle frame (m, quaternion w,x,y,z)
    <joint>              the 23 joints (rad): mean of the retargeted angles over the middle
                         ``hint_window_fraction`` of the contact stage
  Stage 0's base is COMAN's start pose: ``start_distance`` in front of the near face, centred,
  facing +x.

contact_refs.parquet — one row per contact stage and contact link:
    contact_stage int32, link string, surface string
    x, y, z              contact reference in the robot obstacle frame (m)
    nx, ny, nz           outward normal of the robot surface
    human_x, human_y, human_z   the demonstrated point it comes from (human obstacle frame, m)
  Metadata: scaling {scale, anchor_xy, start_distance, human_size, robot_size, ...}.

retarget.mcap — Foxglove JSON:
    /retarget/links      foxglove.FrameTransforms: every COMAN link relative to its URDF parent link,
                         the root (Waist) relative to "obstacle" (the robot obstacle frame)
    /retarget/joints     foxglove.JointStates: the 23 joints
    /retarget/scene      foxglove.SceneUpdate: the robot obstacle and the contact references
"""

from __future__ import annotations

import pyarrow as pa

from schemas import BASE_COLUMNS

COMAN_JOINTS = "coman_joints.parquet"
POSTURE_HINTS = "posture_hints.parquet"
CONTACT_REFS = "contact_refs.parquet"
MCAP = "retarget.mcap"

TOPIC_LINKS = "/retarget/links"
TOPIC_JOINTS = "/retarget/joints"
TOPIC_SCENE = "/retarget/scene"
WORLD_FRAME = "obstacle"

CLAMPED_SUFFIX = "_clamped"
MAPPED_SUFFIX = "_mapped"
HINT_TIME_COLUMNS = ("contact_stage", "t_start", "t_end", "t_hint")


def clamped_column(joint: str) -> str:
    return joint + CLAMPED_SUFFIX


def mapped_column(joint: str) -> str:
    return joint + MAPPED_SUFFIX


def coman_joints_schema(joints) -> pa.Schema:
    fields = [("time_s", pa.float64())]
    fields += [(j, pa.float64()) for j in joints]
    fields += [(clamped_column(j), pa.bool_()) for j in joints]
    fields += [(mapped_column(j), pa.float64()) for j in joints]
    return pa.schema(fields)


def posture_hints_schema(joints) -> pa.Schema:
    fields = [("contact_stage", pa.int32()), ("t_start", pa.float64()), ("t_end", pa.float64()),
              ("t_hint", pa.float64())]
    fields += [(c, pa.float64()) for c in BASE_COLUMNS]
    fields += [(j, pa.float64()) for j in joints]
    return pa.schema(fields)


CONTACT_REFS_SCHEMA = pa.schema([
    ("contact_stage", pa.int32()), ("link", pa.string()), ("surface", pa.string()),
    ("x", pa.float64()), ("y", pa.float64()), ("z", pa.float64()),
    ("nx", pa.float64()), ("ny", pa.float64()), ("nz", pa.float64()),
    ("human_x", pa.float64()), ("human_y", pa.float64()), ("human_z", pa.float64()),
])
