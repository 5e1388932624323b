"""`mcplan inspect PATH`: a readable summary of an artifact, a stage folder, a demo output folder or a raw file."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pyarrow.parquet as pq

from mcplan.artifacts import MANIFEST, parquet_metadata, read_manifest
from mcplan.errors import InputError
from schemas.contacts import CONTACT_STAGES
from schemas.postures import CONTACT_PLAN


def configure(parser) -> None:
    parser.add_argument("path", metavar="PATH",
                        help="a .parquet / .mcap file, a raw .mvnx / .csv / .c3d recording, a stage folder or a demo "
                             "output folder")
    parser.add_argument("--rows", type=int, default=0, metavar="N", help="also print the first N rows of a Parquet file")


def run(args) -> int:
    path = Path(args.path)
    if not path.exists():
        raise InputError("no such file or folder", file=path)
    print(inspect_path(path, rows=args.rows))
    return 0


def inspect_path(path: Path, rows: int = 0) -> str:
    if path.is_dir():
        if (path / MANIFEST).is_file():
            return describe_stage(path)
        stage_dirs = sorted(p.parent for p in path.rglob(MANIFEST))
        if not stage_dirs:
            raise InputError("not a stage folder or demo output folder (no manifest.json below it)", file=path)
        return "\n\n".join(describe_stage(d, brief=True) for d in stage_dirs)
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        return describe_parquet(path, rows)
    if suffix == ".mcap":
        return describe_mcap(path)
    if suffix in (".mvnx", ".csv", ".c3d", ".bvh"):
        return describe_raw(path)
    raise InputError(f"don't know how to inspect a '{suffix}' file", file=path)


def describe_parquet(path: Path, rows: int = 0) -> str:
    try:
        pf = pq.ParquetFile(path)
        table = pf.read()
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file to the user
        raise InputError(f"not a readable Parquet file: {exc}", file=path) from None
    out = [f"{path}", f"  rows: {table.num_rows}   columns: {table.num_columns}   "
                      f"size: {path.stat().st_size / 1e6:.2f} MB"]
    meta = parquet_metadata(path)
    if meta:
        out.append("  metadata:")
        for key, value in sorted(meta.items()):
            text = json.dumps(value, sort_keys=True)
            out.append(f"    {key}: {text if len(text) < 100 else text[:97] + '...'}")
    df = table.to_pandas()
    out.append("  columns:")
    for name, field in zip(table.column_names, table.schema):
        col = df[name]
        line = f"    {name:<28} {str(field.type):<16}"
        if col.dtype.kind in "fiu" and len(col):
            line += f" min {col.min():.6g}  max {col.max():.6g}  mean {col.mean():.6g}  nulls {int(col.isna().sum())}"
        elif col.dtype.kind == "b" and len(col):
            line += f" true {int(col.sum())} / {len(col)}"
        elif len(col):
            values = col.astype(str)
            line += f" {values.nunique()} distinct, e.g. {values.iloc[0][:40]!r}"
        out.append(line)
    if rows:
        out.append(df.head(rows).to_string())
    return "\n".join(out)


def describe_mcap(path: Path) -> str:
    from mcplan.mcap_io import summarize_mcap

    try:
        summary = summarize_mcap(path)
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"not a readable MCAP file: {exc}", file=path) from None
    out = [f"{path}", f"  messages: {summary['message_count']}   time: {summary['start_s']:.3f} .. "
                      f"{summary['end_s']:.3f} s   size: {path.stat().st_size / 1e6:.2f} MB", "  topics:"]
    for topic, info in sorted(summary["topics"].items()):
        out.append(f"    {topic:<32} {info['schema']:<28} {info['messages']} messages")
    return "\n".join(out)


def describe_stage(folder: Path, brief: bool = False) -> str:
    manifest = read_manifest(folder) or {}
    out = [f"{folder}",
           f"  stage: {manifest.get('stage')}   status: {manifest.get('status')}   "
           f"schema: {manifest.get('schema_version')}   wall: {manifest.get('timings', {}).get('wall_s')} s",
           f"  params digest: {str(manifest.get('params_digest'))[:16]}   code: {str(manifest.get('code_version'))[:16]}",
           "  inputs:"]
    out += [f"    {name:<40} {sha[:16]}" for name, sha in sorted(manifest.get("inputs", {}).items())]
    out.append("  outputs:")
    for name, sha in sorted(manifest.get("outputs", {}).items()):
        size = (folder / name).stat().st_size if (folder / name).exists() else 0
        out.append(f"    {name:<40} {sha[:16]}  {size / 1e3:.1f} kB")
    summary = manifest.get("summary") or {}
    if summary:
        out.append("  summary:")
        for key, value in sorted(summary.items()):
            text = json.dumps(value, sort_keys=True, default=str)
            out.append(f"    {key}: {text if len(text) < 120 or not brief else text[:117] + '...'}")
    extra = _stage_specific(manifest.get("stage"), folder)
    if extra and not brief:
        out.append(extra)
    return "\n".join(out)


def _stage_specific(stage: str | None, folder: Path) -> str | None:
    """The stage's own readable table, where it offers one (the contact stages' priority table)."""
    if stage == "contacts" and (folder / CONTACT_STAGES).is_file():
        import pandas as pd

        from stages.contacts.report import format_contact_stage_table

        return format_contact_stage_table(pd.read_parquet(folder / CONTACT_STAGES))
    if stage == "postures" and (folder / CONTACT_PLAN).is_file():
        import pandas as pd

        from stages.postures.artifacts import format_contact_plan

        demonstrated = parquet_metadata(folder / CONTACT_PLAN).get("demonstrated", [])
        return "  the robot's contact plan:\n" + format_contact_plan(pd.read_parquet(folder / CONTACT_PLAN), demonstrated)
    return None


def describe_raw(path: Path) -> str:
    """A raw recording as the ingest readers see it: rate, frames, what it holds."""
    if path.suffix.lower() == ".mvnx":
        from stages.ingest.mvnx import read_mvnx

        rec = read_mvnx(path)
        t = rec.time_s
        return "\n".join([
            f"{path}  (MVNX {rec.mvnx_version}, MVN {rec.mvn_version}, {rec.configuration})",
            f"  frames: {rec.n_frames} normal at {rec.frame_rate:g} Hz, "
            f"{(t[-1] - t[0]) if len(t) else 0:.3f} s; calibration frames: {', '.join(rec.calibration_frames) or '-'}",
            f"  segments ({len(rec.segments)}): {' '.join(rec.segments)}",
            f"  joints ({len(rec.joints)}): {' '.join(rec.joints)}",
            f"  streams: {', '.join(f'{k} x{v.shape[1]}' for k, v in rec.streams.items())}",
        ])
    if path.suffix.lower() == ".bvh":
        return describe_bvh(path)
    from stages.ingest.c3d import read_c3d
    from stages.ingest.motive import read_motive_csv

    if path.suffix.lower() == ".c3d":
        take = read_c3d(path)
        source = ", ".join(take.metadata.get(k, "") for k in ("MANUFACTURER:COMPANY", "MANUFACTURER:SOFTWARE")
                           if take.metadata.get(k))
        lines = [f"{path}  (C3D, {take.length_unit}{', ' + source if source else ''})",
                 f"  frames: {take.n_frames} at {take.frame_rate:g} Hz, numbered {take.frame[0]}..{take.frame[-1]}; "
                 f"points: {take.metadata['POINT:USED']}, model outputs left out: {len(take.ignored_columns)}"]
    else:
        take = read_motive_csv(path)
        lines = [f"{path}  (Motive CSV {take.format_version}, {take.length_unit})",
                 f"  frames: {take.n_frames} at {take.frame_rate:g} Hz; metadata keys: {', '.join(take.metadata)}"]
    lines += [
              f"  rigid bodies ({len(take.rigid_bodies)}): {' '.join(b.key for b in take.rigid_bodies) or '-'}",
              f"  markers ({len(take.markers)}):"]
    for marker in take.markers:
        valid = marker.valid.mean() * 100 if take.n_frames else 0.0
        lines.append(f"    {marker.key:<32} {marker.type:<20} valid {valid:5.1f} %")
    return "\n".join(lines)


def describe_bvh(path: Path) -> str:
    from stages.ingest.bvh import read_bvh

    rec = read_bvh(path)
    t = rec.time_s
    return "\n".join([
        f"{path}  (BVH, {rec.skeleton_style} skeleton, {rec.length_unit} -> m, "
        f"standing height {rec.standing_height_m:.3f} m)",
        f"  frames: {rec.n_frames} at {rec.frame_rate:g} Hz (Frame Time {rec.frame_time_s:g} s), "
        f"{(t[-1] - t[0]) if len(t) else 0:.3f} s",
        f"  file axes -> x forward, y left, z up: {rec.zup_rotation.astype(int).tolist()}",
        f"  BVH joints ({len(rec.bvh_joints)}): {' '.join(rec.bvh_joints)}",
        "  segments: " + ", ".join(f"{seg} <- {src}" for seg, src in rec.segment_joints.items()),
    ])
