"""Stage ingest: Xsens MVNX (or BVH) and OptiTrack / Vicon markers to normalised Parquet and MCAP.

Reads the demo folder's suit recording — ``xsens.mvnx``, or a BVH file
``xsens.bvh`` / ``demo.bvh`` in its place (at most one of the three) — and/or
one marker recording (at least one recording) with ``scene.yaml``.  The marker
recording is a Motive CSV export ``optitrack.csv`` or a C3D file
``optitrack.c3d`` / ``markers.c3d`` (stages/ingest/c3d.py; two of them in one
folder is an error).  The up axis of the marker recording is scene.yaml
``human.optitrack.up_axis``; when it is not given, ``y`` for a Motive CSV
(Motive's default) and ``z`` for a C3D file (Vicon's lab frame).  It writes
(schemas/ingest.py):

* ``markers.parquet`` — the markers in the obstacle frame, which the
  table markers define (scene.yaml ``human.obstacle``), short gaps filled;
* ``xsens_segments.parquet`` / ``xsens_joints.parquet`` — Xsens segment poses
  in the obstacle frame, joint angles in radians (a BVH file gives the 23
  segments through models/bvh_skeletons.yaml, and no MVN joint angles);
* ``rigid_bodies.parquet`` when the export has rigid bodies;
* ``ingest.mcap`` for Foxglove.

With both recordings, the clock offset and the Xsens-world-to-obstacle
transform are estimated from the body markers (cross-correlation of speeds,
then a joint least-squares fit starting from scene.yaml's approximate pose);
with Xsens alone, scene.yaml's pose is used as it is.
"""

from __future__ import annotations

import numpy as np

from mcplan.errors import InputError, StageError
from schemas import ingest as S
from stages.ingest import frames as F
from stages.ingest.bvh import BvhRecording, read_bvh
from stages.ingest.c3d import read_c3d
from stages.ingest.motive import read_motive_csv
from stages.ingest.mvnx import read_mvnx
from stages.ingest.tables import (empty_table, markers_table, rigid_bodies_table, write_mcap,
                                  xsens_joints_table, xsens_segments_table)

CONSUMES: dict = {}  # upstream stage -> the files of it this stage reads
RAW_INPUTS = ("scene.yaml",)
SUIT_FILES = ("xsens.mvnx", "xsens.bvh", "demo.bvh")   # the suit recording: at most one of them
MARKER_FILES = {"optitrack.csv": read_motive_csv, "optitrack.c3d": read_c3d, "markers.c3d": read_c3d}
OPTIONAL_INPUTS = (*SUIT_FILES, *MARKER_FILES)
PARAM_SECTIONS = ("ingest",)

XSENS_STREAMS = ("orientation", "position", "jointAngle", "centerOfMass", "footContacts")


def run(ctx) -> dict:
    suit_path, marker_path = _suit_file(ctx), _marker_recording(ctx)
    if suit_path is None and marker_path is None:
        raise InputError("the demo folder has neither xsens.mvnx nor optitrack.csv (at least one is required; "
                         "xsens.bvh or demo.bvh may stand in for xsens.mvnx, optitrack.c3d or markers.c3d for "
                         "optitrack.csv)", file=ctx.demo_dir)
    scene_file = ctx.demo_dir / "scene.yaml"
    human = ctx.scene["human"]
    params = ctx.params
    rec = read_suit(suit_path, params) if suit_path else None
    take = MARKER_FILES[marker_path.name](marker_path) if marker_path else None
    _check_plausible(rec, take, params["max_abs_position_m"])
    summary: dict = {"xsens": None, "optitrack": None}

    optitrack = _optitrack_in_obstacle(take, human, scene_file) if take else None
    if rec is not None:
        _require_streams(rec)
        R0, t0 = _scene_xsens_pose(human, scene_file)
        reg = _register(rec, take, optitrack, R0, t0, params, human) if take else None
        R, t = (reg.R, reg.t) if reg else (R0, t0)
        clock_offset = reg.clock_offset_s if reg else None
        xsens_pose = _pose_report(R, t, "registered to OptiTrack markers" if reg else "scene.yaml", reg, R0, t0)
        summary["xsens"] = {"frames": rec.n_frames, "frame_rate_hz": rec.frame_rate, "segments": len(rec.segments),
                            "joints": len(rec.joints), "duration_s": _duration(rec.time_s),
                            "frame_index_gaps": int(np.sum(np.diff(rec.frame_index) > 1)),
                            **_format_summary(rec)}
    else:
        clock_offset, xsens_pose = None, None

    # markers move to the Xsens clock only when the offset is known (both recordings, body markers)
    marker_clock = "xsens" if clock_offset is not None else "optitrack"
    meta = {"frame": S.OBSTACLE_FRAME, "clock": "xsens" if rec is not None else "optitrack",
            "clock_offset_s": clock_offset, "xsens_to_obstacle": xsens_pose}
    seg_table = joint_table = None
    if rec is not None:
        seg_table = xsens_segments_table(rec, R, t)
        joint_table = xsens_joints_table(rec)
        ctx.write_parquet(seg_table, S.XSENS_SEGMENTS, **meta, **suit_metadata(rec))
        ctx.write_parquet(joint_table, S.XSENS_JOINTS, **meta, joints=rec.joints, convention=joint_convention(rec))
    else:
        ctx.write_parquet(empty_table("frame"), S.XSENS_SEGMENTS, **meta, segments=[], note="no xsens.mvnx")
        ctx.write_parquet(empty_table("frame"), S.XSENS_JOINTS, **meta, joints=[], note="no xsens.mvnx")

    marker_table, marker_names = None, []
    if take is not None:
        R_o, t_o, obstacle_report = optitrack
        time_s = take.time_s + (clock_offset or 0.0)
        marker_table, described, stats = markers_table(take, R_o, t_o, time_s, params)
        marker_names = [d["column"] for d in described]
        marker_meta = {**meta, "clock": marker_clock}
        ctx.write_parquet(marker_table, S.MARKERS, **marker_meta, markers=described,
                          obstacle_from_optitrack=obstacle_report, units_from=take.length_unit,
                          max_gap_fill_s=params["max_gap_fill_s"])
        bodies = rigid_bodies_table(take, R_o, t_o, time_s)
        if bodies is not None:
            ctx.write_parquet(bodies, S.RIGID_BODIES, **marker_meta, obstacle_from_optitrack=obstacle_report)
        summary["optitrack"] = {"file": marker_path.name, "frames": take.n_frames, "frame_rate_hz": take.frame_rate,
                                "length_unit": take.length_unit, "format_version": take.format_version,
                                "encoding": take.encoding,
                                "markers": len(take.markers), "rigid_bodies": len(take.rigid_bodies),
                                "duration_s": _duration(take.time_s),
                                "samples_filled": sum(s["filled"] for s in stats.values()),
                                "samples_missing": sum(s["missing"] for s in stats.values()),
                                "markers_never_seen": sorted(k for k, s in stats.items() if s["valid"] == 0),
                                "obstacle_frame": obstacle_report}
    else:
        ctx.write_parquet(empty_table("frame"), S.MARKERS, **meta, markers=[], note="no marker recording")

    write_mcap(ctx.out_dir / S.MCAP, segments=seg_table, segment_names=rec.segments if rec is not None else [],
               markers=marker_table, marker_names=marker_names, obstacle_size=human["obstacle"]["size"],
               frame=S.OBSTACLE_FRAME, metadata={**meta, "stage": "ingest", "demo": ctx.demo}, params=params)
    summary["clock_offset_s"] = clock_offset
    summary["markers_clock"] = marker_clock if take is not None else None
    summary["xsens_to_obstacle"] = xsens_pose
    return summary


def _one_present(ctx, names, what: str):
    """The demo folder's one file among ``names``, or None; two are ambiguous."""
    present = [name for name in names if ctx.raw(name) is not None]
    if len(present) > 1:
        raise InputError(f"the demo folder has {' and '.join(present)}: keep exactly one {what}", file=ctx.demo_dir)
    return ctx.raw(present[0]) if present else None


def _marker_recording(ctx):
    return _one_present(ctx, MARKER_FILES, "marker recording")


# -- the suit recording -------------------------------------------------------------

def _suit_file(ctx):
    return _one_present(ctx, SUIT_FILES, "suit recording")


def read_suit(path, params: dict):
    """An MvnxRecording, or a BvhRecording with the same attributes (by the file's suffix)."""
    if path.suffix.lower() == ".bvh":
        return read_bvh_with(path, params)
    return read_mvnx(path, streams=XSENS_STREAMS)


def read_bvh_with(path, params: dict) -> BvhRecording:
    """A BVH file read with the ingest parameters' unit and up-axis choices."""
    return read_bvh(path, length_unit=params.get("bvh_length_unit", "auto"), up_axis=params.get("bvh_up_axis", "auto"))


def suit_metadata(rec) -> dict:
    """xsens_segments.parquet metadata describing the recording."""
    meta = {"segments": rec.segments, "segment_points": rec.segment_points, "foot_contacts": rec.foot_contacts}
    if isinstance(rec, BvhRecording):
        meta["bvh"] = rec.describe()
    return meta


def joint_convention(rec) -> str:
    if isinstance(rec, BvhRecording):
        return "none: a BVH file has no MVN joint angles (time_s and frame only)"
    return "MVN jointAngle, ISB ZXY Euler, values about x, y, z, rad"


def _format_summary(rec) -> dict:
    if isinstance(rec, BvhRecording):
        described = rec.describe()
        return {"format": "bvh", **{k: described[k] for k in ("skeleton_style", "length_unit", "standing_height_m")},
                "rest_pose_max_deviation_deg": max(described["rest_pose_deviation_deg"].values())}
    return {"format": "mvnx", "mvnx_version": rec.mvnx_version}


# -- scene -----------------------------------------------------------------------

def _check_plausible(rec, take, limit: float) -> None:
    """Positions far outside any capture volume are corrupt data, not motion: name the first one."""
    if rec is not None:
        for name in ("position", "centerOfMass"):
            values = rec.streams.get(name)
            if values is None or not len(values):
                continue
            rows = np.flatnonzero(np.any(np.abs(values) > limit, axis=1))
            if len(rows):
                r = int(rows[0])
                raise InputError(f"implausible <{name}> value {values[r][np.abs(values[r]) > limit][0]:.6g} m "
                                 f"(beyond ±{limit:g} m)", file=rec.path, line=int(rec.frame_line[r]),
                                 frame=int(rec.frame_index[r]))
    if take is not None:
        for marker in [*take.markers, *take.rigid_bodies]:
            rows = np.flatnonzero(np.any(np.abs(marker.xyz) > limit, axis=1))
            if len(rows):
                r = int(rows[0])
                raise InputError(f"implausible position of {marker.key}: {np.nanmax(np.abs(marker.xyz[r])):.6g} m "
                                 f"(beyond ±{limit:g} m)", file=take.path, frame=int(take.frame[r]))


def _scene_value(human: dict, keys: tuple, scene_file, kind: str):
    node = human
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            raise InputError(f"missing key 'human.{'.'.join(keys)}'", file=scene_file)
        node = node[key]
    dotted = "human." + ".".join(keys)
    if kind == "number" and not _is_number(node):
        raise InputError(f"'{dotted}' must be a number, got {node!r}", file=scene_file)
    if kind == "triple" and not (isinstance(node, list) and len(node) == 3 and all(_is_number(v) for v in node)):
        raise InputError(f"'{dotted}' must be three numbers, got {node!r}", file=scene_file)
    if kind == "names" and not (isinstance(node, list) and len(node) >= 3 and all(isinstance(v, str) for v in node)):
        raise InputError(f"'{dotted}' must list at least three marker names (the corner first), got {node!r}",
                         file=scene_file)
    return node


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)


def _scene_xsens_pose(human, scene_file):
    translation = _scene_value(human, ("xsens_to_obstacle", "translation"), scene_file, "triple")
    yaw = _scene_value(human, ("xsens_to_obstacle", "yaw_deg"), scene_file, "number")
    return F.yaw_matrix(np.radians(yaw)), np.asarray(translation, dtype=float)


# -- OptiTrack ---------------------------------------------------------------------

def _optitrack_in_obstacle(take, human, scene_file):
    """(R, t) from Motive's raw axes to the obstacle frame, and a report of how it was found."""
    names = _scene_value(human, ("obstacle", "markers"), scene_file, "names")
    _scene_value(human, ("obstacle", "corner_marker_position"), scene_file, "triple")
    up_axis = (human.get("optitrack") or {}).get("up_axis", take.default_up_axis)
    up = F.up_axis_rotation(up_axis, file=scene_file)
    table_xyz = {}
    for name in names:
        marker = take.marker(name)
        if marker is None:
            raise InputError(f"table marker '{name}' (scene.yaml human.obstacle.markers) is not in the export",
                             file=take.path)
        if not marker.valid.any():
            raise InputError(f"table marker '{name}' is never visible", file=take.path)
        table_xyz[name] = np.median(marker.xyz[marker.valid], axis=0) @ up.T
    frame = F.obstacle_frame_from_table(table_xyz, human["obstacle"], file=scene_file)
    R, t = frame.R @ up, frame.t
    report = {"rotation": R.round(12).tolist(), "translation": t.round(9).tolist(), "method": frame.method,
              "residual_m": round(frame.residual_m, 6), "edge_yaw_spread_deg": round(frame.yaw_spread_deg, 4),
              "up_axis": up_axis}
    return R, t, report


# -- Xsens ----------------------------------------------------------------------

def _require_streams(rec) -> None:
    for name in ("position", "orientation"):
        if name not in rec.streams:
            raise InputError(f"the MVNX file has no <{name}> stream in its frames", file=rec.path)
    if rec.n_frames < 2:
        raise InputError(f"the recording has {rec.n_frames} frames; at least 2 are needed", file=rec.path)


def _register(rec, take, optitrack, R0, t0, params, human):
    """Clock offset and Xsens-to-obstacle transform from the body markers, or None when there are none."""
    R_o, t_o, _ = optitrack
    table = set(human["obstacle"]["markers"])
    body = {}
    for marker in take.markers:
        if marker.name in table or marker.name.startswith("Unlabeled") or marker.type != "Marker":
            continue
        if marker.valid.sum() >= int(params["min_marker_samples"]):
            body[marker.key] = (F.transform_points(R_o, t_o, marker.xyz), marker.valid)
    if len(body) < 2:
        return None
    pos = rec.segment_stream("position")
    quat = rec.segment_stream("orientation")
    seg_xyz = {seg: pos[:, k] for k, seg in enumerate(rec.segments)}
    seg_quat = {seg: quat[:, k] for k, seg in enumerate(rec.segments)}
    # speeds do not depend on the unknown rotation: correlate in the Xsens world directly
    best = None
    for clock in F.estimate_clock_offset(rec.time_s, seg_xyz, take.time_s, body, params):
        try:  # the highest correlation peak first; a lower one only when the fit says the first was wrong
            reg = F.register_xsens(rec.time_s, seg_xyz, seg_quat, take.time_s, body, clock, R0, t0, params,
                                   refine_clock=bool(params["refine_clock_offset"]))
        except StageError:
            continue
        reg.correlation_offset_s, reg.correlation_peak = clock.offset_s, clock.peak_score
        if best is None or reg.rms_m < best.rms_m:
            best = reg
        if reg.rms_m <= float(params["good_registration_rms_m"]):
            break
    if best is None:
        raise StageError("no body marker overlaps the Xsens recording at any plausible clock offset", stage="ingest")
    reg = best
    if reg.rms_m > float(params["max_registration_rms_m"]):
        raise StageError(f"registering Xsens to the OptiTrack markers failed: RMS residual {reg.rms_m * 1000:.1f} mm "
                         f"> {float(params['max_registration_rms_m']) * 1000:.0f} mm (markers "
                         f"{', '.join(sorted(body))}; clock offset {reg.clock_offset_s:+.3f} s)", stage="ingest")
    return reg


def _pose_report(R, t, method, reg, R0, t0) -> dict:
    yaw = float(np.degrees(np.arctan2(R[1, 0], R[0, 0])))
    report = {"rotation": R.round(12).tolist(), "translation": [round(float(v), 9) for v in t],
              "yaw_deg": round(yaw, 6), "method": method,
              "scene_translation": [float(v) for v in t0],
              "scene_yaw_deg": round(float(np.degrees(np.arctan2(R0[1, 0], R0[0, 0]))), 6)}
    if reg is not None:
        report.update({"rms_m": round(reg.rms_m, 6), "samples": reg.samples,
                       "marker_rms_m": {k: round(v, 6) for k, v in reg.marker_rms_m.items()},
                       "marker_segments": reg.marker_segments,
                       "marker_offsets_m": {k: [round(x, 6) for x in v] for k, v in reg.marker_offsets.items()},
                       "clock_offset_s": round(reg.clock_offset_s, 6),
                       "clock_offset_correlation_s": round(reg.correlation_offset_s, 6),
                       "clock_correlation_peak": round(reg.correlation_peak, 4)})
    return report


def _duration(time_s) -> float:
    return round(float(time_s[-1] - time_s[0]), 6) if len(time_s) else 0.0
