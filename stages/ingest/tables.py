"""Building the ingest tables (schemas/ingest.py) and the MCAP recording from read data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from mcplan.mcap_io import FoxgloveMcapWriter, color, frame_transforms_json, pose, stamp, stamp_json, vec3
from schemas import ingest as S
from stages.ingest.frames import fill_gaps, rotate_quaternions, transform_points


def xsens_segments_table(rec, R: np.ndarray, t: np.ndarray) -> pa.Table:
    """Segment poses of an MvnxRecording, moved into a frame by (R, t)."""
    n = rec.n_frames
    cols = {"time_s": rec.time_s, "frame": rec.frame_index}
    pos = rec.segment_stream("position")
    quat = rec.segment_stream("orientation")
    for k, seg in enumerate(rec.segments):
        xyz = transform_points(R, t, pos[:, k]) if pos is not None else np.full((n, 3), np.nan)
        q = rotate_quaternions(R, quat[:, k]) if quat is not None else np.full((n, 4), np.nan)
        for name, values in zip(S.segment_columns(seg), np.column_stack([xyz, q]).T):
            cols[name] = values
    com = rec.streams.get("centerOfMass")
    if com is not None and com.shape[1] >= 3:
        for axis, values in zip("xyz", transform_points(R, t, com[:, :3]).T):
            cols[f"com_{axis}"] = values
    contacts = rec.streams.get("footContacts")
    if contacts is not None:
        for k, label in enumerate(rec.foot_contacts):
            cols[f"contact_{label}"] = contacts[:, k] > 0.5
    return pa.table(cols)


def xsens_joints_table(rec) -> pa.Table:
    cols = {"time_s": rec.time_s, "frame": rec.frame_index}
    angles = rec.streams.get("jointAngle")
    if angles is not None:
        rad = np.radians(angles).reshape(rec.n_frames, len(rec.joints), 3)
        for k, joint in enumerate(rec.joints):
            for name, values in zip(S.joint_columns(joint), rad[:, k].T):
                cols[name] = values
    return pa.table(cols)


def empty_table(*extra: str) -> pa.Table:
    return pa.table({"time_s": pa.array([], pa.float64()), **{c: pa.array([], pa.float64()) for c in extra}})


def markers_table(take, R, t, time_s, params) -> tuple[pa.Table, list[dict], dict]:
    """Markers of a MotiveTake moved by (R, t) (from Motive's raw axes), short gaps filled.

    Returns the table, the marker descriptions and per-marker gap statistics.
    """
    max_gap = int(np.floor(float(params["max_gap_fill_s"]) * take.frame_rate + 1e-9))
    cols = {"time_s": time_s, "optitrack_time_s": take.time_s, "frame": take.frame}
    described, stats = [], {}
    for marker in take.markers:
        xyz = transform_points(R, t, marker.xyz)
        valid = marker.valid
        xyz, filled = fill_gaps(xyz, valid, max_gap, params["gap_fill_method"])
        x, y, z, v, f = S.marker_columns(marker.key)
        cols[x], cols[y], cols[z] = xyz.T
        cols[v], cols[f] = valid, filled
        described.append({"column": marker.key, "type": marker.type, "name": marker.name, "id": marker.id,
                          "labelled": not marker.name.startswith("Unlabeled")})
        stats[marker.key] = {"valid": int(valid.sum()), "filled": int(filled.sum()),
                             "missing": int((~valid & ~filled).sum())}
    return pa.table(cols), described, stats


def rigid_bodies_table(take, R, t, time_s) -> pa.Table | None:
    if not take.rigid_bodies:
        return None
    cols = {"time_s": time_s, "optitrack_time_s": take.time_s, "frame": take.frame}
    for body in take.rigid_bodies:
        xyz = transform_points(R, t, body.xyz)
        q = rotate_quaternions(R, body.quat_wxyz)
        for suffix, values in zip(("x", "y", "z", "qw", "qx", "qy", "qz"), np.column_stack([xyz, q]).T):
            cols[f"{body.key}_{suffix}"] = values
        cols[f"{body.key}_valid"] = body.valid
        if body.error_m is not None:
            cols[f"{body.key}_error_m"] = body.error_m
    return pa.table(cols)


def write_mcap(path: Path, *, segments: pa.Table | None, segment_names, markers: pa.Table | None,
               marker_names, obstacle_size, frame: str, metadata: dict, params: dict) -> float:
    """ingest.mcap: markers and obstacle as SceneUpdate, segments as FrameTransforms.  Returns the time origin."""
    times = [tab.column("time_s").to_numpy() for tab in (segments, markers) if tab is not None and tab.num_rows]
    origin = min([0.0] + [float(np.nanmin(t)) for t in times])
    radius = float(params["mcap_marker_radius_m"])
    with FoxgloveMcapWriter(path, metadata={**metadata, "time_origin_s": origin}) as writer:
        if obstacle_size is not None:
            d, w, h = (float(v) for v in obstacle_size)
            cube = {"pose": pose((d / 2, 0.0, h / 2)), "size": vec3((d, w, h)), "color": color(0.6, 0.45, 0.3, 0.8)}
            writer.write(S.TOPIC_OBSTACLE, "foxglove.SceneUpdate", 0.0, {"deletions": [], "entities": [{
                "timestamp": stamp(0.0), "frame_id": frame, "id": "obstacle", "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": True, "cubes": [cube]}]})
        if segments is not None and segments.num_rows:
            _write_segments(writer, segments, segment_names, frame, origin)
        if markers is not None and markers.num_rows and marker_names:
            _write_markers(writer, markers, marker_names, frame, origin, radius)
    return origin


def _write_segments(writer, table, names, frame, origin) -> None:
    time_s = table.column("time_s").to_numpy()
    poses = np.stack([np.column_stack([table.column(c).to_numpy() for c in S.segment_columns(seg)])
                      for seg in names], axis=1)                       # (n, segments, x y z qw qx qy qz)
    finite = np.all(np.isfinite(poses), axis=2)
    # Foxglove wants the rotation as x, y, z, w
    ordered = poses[:, :, [0, 1, 2, 4, 5, 6, 3]]
    for i, t in enumerate(time_s):
        shown = [k for k in range(len(names)) if finite[i, k]]
        writer.write_json_text(S.TOPIC_SEGMENTS, "foxglove.FrameTransforms", t - origin, frame_transforms_json(
            t - origin, frame, [names[k] for k in shown], ordered[i, shown].tolist()))


def _write_markers(writer, table, names, frame, origin, radius) -> None:
    time_s = table.column("time_s").to_numpy()
    xyz = np.stack([np.column_stack([table.column(f"{m}_{a}").to_numpy() for a in "xyz"]) for m in names], axis=1)
    valid = np.column_stack([table.column(f"{m}_valid").to_numpy(zero_copy_only=False) for m in names])
    filled = np.column_stack([table.column(f"{m}_filled").to_numpy(zero_copy_only=False) for m in names])
    xyz = np.round(np.nan_to_num(xyz), 6).tolist()
    size = json.dumps(vec3((2 * radius, 2 * radius, 2 * radius)), separators=(",", ":"))
    colours = {True: json.dumps(color(0.1, 0.8, 0.2), separators=(",", ":")),        # measured
               False: json.dumps(color(1.0, 0.6, 0.0), separators=(",", ":"))}       # filled
    sphere = ('{"pose":{"position":{"x":%.6f,"y":%.6f,"z":%.6f},"orientation":{"x":0,"y":0,"z":0,"w":1}},'
              '"size":' + size + ',"color":%s}')
    entity_head = f'"frame_id":{json.dumps(frame)},"id":"markers","lifetime":{{"sec":0,"nsec":0}},"frame_locked":false'
    for i, t in enumerate(time_s):
        spheres = [sphere % (*xyz[i][k], colours[bool(valid[i, k])])
                   for k in range(len(names)) if valid[i, k] or filled[i, k]]
        writer.write_json_text(S.TOPIC_MARKERS, "foxglove.SceneUpdate", t - origin,
                               f'{{"deletions":[],"entities":[{{"timestamp":{stamp_json(t - origin)},{entity_head},'
                               f'"spheres":[{",".join(spheres)}]}}]}}')
