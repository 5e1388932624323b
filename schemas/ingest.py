"""Artifacts of the ingest stage (and of `mcplan ingest FILE...`).

All tables are *wide*: one row per recorded frame, never a frame dropped
(a sample that is missing is NaN with its flag false).  Units SI, Z-up,
quaternions w,x,y,z, angles in radians.

xsens_segments.parquet — one row per normal MVNX frame (or per BVH motion row)
    time_s          Xsens clock: frame index / frameRate (s); for BVH row / (1 / Frame Time)
    frame           the MVNX frame index; for BVH the motion row, from 0
    <Seg>_x _y _z   segment origin position (m), for every MVNX segment (Pelvis, L5, ..., LeftToe)
    <Seg>_qw _qx _qy _qz   segment orientation
    com_x com_y com_z      centre of mass (m), when the file has it
    contact_<label>        MVN foot contact flags (bool), when the file has them
  In the obstacle frame for the stage; in the Xsens world for `mcplan ingest`.
  Metadata: frame ("obstacle" or "xsens_world"), segments, segment_points
  (MVNX point definitions: segment -> label -> position in the segment frame, m),
  xsens_to_obstacle {rotation (row-major 3x3), translation, yaw_deg, method, rms_m}.
  From a BVH file (stages/ingest/bvh.py): the 23 segments mapped from the BVH
  joints by models/bvh_skeletons.yaml, in the file's world turned Z-up, x forward
  ("xsens_world"), orientations such that the BVH rest pose is Xsens's identity
  pose; no com_* or contact_* columns, segment_points empty; metadata "bvh"
  {format, skeleton_style, length_unit, standing_height_m, zup_rotation,
  frame_time_s, segment_joints}.

xsens_joints.parquet — one row per normal MVNX frame (or per BVH motion row)
    time_s, frame
    <joint>_x _y _z  MVN jointAngle (rad): the three Euler angles of the ISB ZXY
                     decomposition, listed as MVNX lists them (about x, y, z)
  Metadata: joints, convention.
  From a BVH file: time_s and frame only, joints [] — BVH channels are Euler
  angles about the exporter's own joint frames, not MVN's ISB joint angles, and
  no stage reads this table (retarget and contacts use xsens_segments.parquet).

markers.parquet — one row per frame of the marker recording (Motive CSV or C3D)
    time_s          on the Xsens clock when both recordings exist (OptiTrack time
                    + clock_offset_s), else on the OptiTrack clock; metadata "clock" says which
    optitrack_time_s  Frame / Export Frame Rate (s); for a C3D, (frame - 1) / POINT:RATE, so that
                    a capture's first frame is at 0 s in both formats
    frame           the Motive frame number; for a C3D, the C3D frame number (from
                    TRIAL:ACTUAL_START_FIELD or the header: 1 for a capture's first frame,
                    50, 51, ... for a trial cut from frame 50)
    <marker>_x _y _z   position (m); NaN where missing (a C3D point with a negative
                       residual, or at exactly (0, 0, 0), is missing)
    <marker>_valid     measured in this frame
    <marker>_filled    interpolated across a short gap (valid is false there)
  Marker names as in Motive; a name used by two Types becomes "<name> [<Type>]".
  C3D: the POINT:LABELS / LABELS2 / ... label; a point without one "Unlabeled <n>", a
  label several points share "<label> [<n>]" (n the 1-based point number); model
  outputs stored as points (POINT:ANGLES, FORCES, MOMENTS, POWERS, SCALARS) are left out.
  In the obstacle frame for the stage; the recording's world turned Z-up for `mcplan ingest`
  (up axis: scene.yaml human.optitrack.up_axis / --up-axis; by default y for a Motive CSV, z for a C3D).
  Metadata: frame, clock, clock_offset_s, markers [{column, type, name, id, labelled}],
  obstacle_from_optitrack {rotation, translation, method, residual_m, up_axis}, units_from
  (Motive's Length Units, or a C3D's POINT:UNITS).

rigid_bodies.parquet — only when the export has rigid bodies
    time_s, optitrack_time_s, frame, <body>_x _y _z _qw _qx _qy _qz, <body>_valid, <body>_error_m

ingest.mcap
    /markers            foxglove.SceneUpdate, one per marker frame (spheres, frame "obstacle")
    /obstacle           foxglove.SceneUpdate, the obstacle box once at the start
    /xsens/segments     foxglove.FrameTransforms, one per MVNX frame (parent "obstacle")
  Log time = time_s - time_origin_s (metadata), so that no time is negative.
"""

from __future__ import annotations

SEGMENT_POSITION = ("x", "y", "z")
SEGMENT_QUATERNION = ("qw", "qx", "qy", "qz")
JOINT_ANGLES = ("x", "y", "z")
MARKER_FIELDS = ("x", "y", "z", "valid", "filled")

XSENS_SEGMENTS = "xsens_segments.parquet"
XSENS_JOINTS = "xsens_joints.parquet"
MARKERS = "markers.parquet"
RIGID_BODIES = "rigid_bodies.parquet"
MCAP = "ingest.mcap"

TOPIC_MARKERS = "/markers"
TOPIC_OBSTACLE = "/obstacle"
TOPIC_SEGMENTS = "/xsens/segments"
OBSTACLE_FRAME = "obstacle"


def segment_columns(segment: str) -> list[str]:
    return [f"{segment}_{c}" for c in SEGMENT_POSITION + SEGMENT_QUATERNION]


def joint_columns(joint: str) -> list[str]:
    return [f"{joint}_{c}" for c in JOINT_ANGLES]


def marker_columns(marker: str) -> list[str]:
    return [f"{marker}_{c}" for c in MARKER_FIELDS]
