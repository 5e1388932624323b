"""`mcplan ingest FILE... --out DIR`: convert MVNX / BVH / Motive CSV / C3D files to Parquet (+ MCAP) on their own.

No scene is needed: each file stays in its native frame (Xsens world; a BVH
file's world turned Z-up, x forward, as stages/ingest/bvh.py describes; the
marker world turned Z-up by ``--up-axis``: by default y for a Motive CSV,
z for a C3D file), on its own clock.  Every input is read
and checked before anything is written; each file's artifacts then appear
atomically in ``DIR/<file stem>/`` (schemas/ingest.py describes them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mcplan.artifacts import atomic_directory, sha256_file, write_parquet
from mcplan.config import load_config
from mcplan.errors import InputError
from schemas import SCHEMA_VERSION
from schemas import ingest as S

C3D_MAGIC = 0x50  # the second byte of every C3D file


def configure(parser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="MVNX (.mvnx), BVH (.bvh), Motive CSV (.csv) or C3D (.c3d) exports")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (one sub-folder per file)")
    parser.add_argument("--up-axis", default=None, choices=("x", "y", "z"),
                        help="the marker recording's up axis, turned into Z-up (default: y for a Motive CSV, "
                             "Motive's default; z for a C3D file)")
    parser.add_argument("--no-mcap", action="store_true", help="write the Parquet tables only")
    parser.add_argument("--config", metavar="FILE", help="YAML file overriding config/defaults.yaml")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="ingest.KEY=VALUE",
                        help="override one ingest parameter (repeatable)")


def file_kind(path: Path) -> str:
    """'mvnx', 'bvh', 'motive' or 'c3d', from the first bytes (the suffix only breaks ties)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=path) from None
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if text.startswith(b"Format Version"):
        return "motive"
    if text.startswith(b"<"):
        return "mvnx"
    if text.startswith(b"HIERARCHY"):
        return "bvh"
    if len(head) > 1 and head[1] == C3D_MAGIC and 2 <= head[0] < 0x20:  # parameter-block pointer, then 'P'
        return "c3d"
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix in (".mvnx", ".xml"):
        return "mvnx"
    if suffix == ".csv":
        return "motive"
    if suffix == ".c3d":
        return "c3d"
    raise InputError("neither an MVNX file, a BVH file, a Motive CSV export nor a C3D file (unknown file type)",
                     file=path, line=1)


def convert(path: Path, kind: str, params: dict, up_axis: str | None):
    """Read one file; returns (artifact name -> (table, metadata), mcap arguments, one-line summary)."""
    from stages.ingest import joint_convention, read_bvh_with, suit_metadata
    from stages.ingest.c3d import read_c3d
    from stages.ingest.frames import up_axis_rotation
    from stages.ingest.motive import read_motive_csv
    from stages.ingest.mvnx import read_mvnx
    from stages.ingest.tables import markers_table, rigid_bodies_table, xsens_joints_table, xsens_segments_table

    base = {"schema_version": SCHEMA_VERSION, "stage": "ingest", "source": path.name,
            "provenance": {path.name: sha256_file(path)}}
    if kind in ("mvnx", "bvh"):
        rec = read_mvnx(path) if kind == "mvnx" else read_bvh_with(path, params)
        meta = {**base, "frame": "xsens_world", "clock": "xsens", "frame_rate_hz": rec.frame_rate}
        segments = xsens_segments_table(rec, np.eye(3), np.zeros(3))
        tables = {S.XSENS_SEGMENTS: (segments, {**meta, **suit_metadata(rec)}),
                  S.XSENS_JOINTS: (xsens_joints_table(rec), {**meta, "joints": rec.joints,
                                                             "convention": joint_convention(rec)})}
        mcap = {"segments": tables[S.XSENS_SEGMENTS][0], "segment_names": rec.segments, "markers": None,
                "marker_names": [], "frame": "xsens_world", "metadata": meta}
        line = f"{rec.n_frames} frames at {rec.frame_rate:g} Hz, {len(rec.segments)} segments, {len(rec.joints)} joints"
        if kind == "bvh":
            line += f" ({rec.skeleton_style} skeleton, {rec.length_unit} -> m)"
        return tables, mcap, line
    take = read_c3d(path) if kind == "c3d" else read_motive_csv(path)
    up_axis = up_axis or take.default_up_axis
    R = up_axis_rotation(up_axis)
    meta = {**base, "frame": f"optitrack_zup_from_{up_axis}", "clock": "optitrack", "frame_rate_hz": take.frame_rate,
            "units_from": take.length_unit}
    table, described, stats = markers_table(take, R, np.zeros(3), take.time_s, params)
    tables = {S.MARKERS: (table, {**meta, "markers": described})}
    bodies = rigid_bodies_table(take, R, np.zeros(3), take.time_s)
    if bodies is not None:
        tables[S.RIGID_BODIES] = (bodies, meta)
    mcap = {"segments": None, "segment_names": [], "markers": table, "marker_names": [d["column"] for d in described],
            "frame": meta["frame"], "metadata": meta}
    missing = sorted(k for k, s in stats.items() if s["valid"] == 0)
    line = (f"{take.n_frames} frames at {take.frame_rate:g} Hz, {len(take.markers)} markers, "
            f"{len(take.rigid_bodies)} rigid bodies, {take.length_unit} -> m"
            + (f", never seen: {', '.join(missing)}" if missing else ""))
    return tables, mcap, line


def run(args) -> int:
    from stages.ingest.tables import write_mcap

    params = load_config(args.config, args.sets).get("ingest", {})
    paths = [Path(f) for f in args.files]
    stems = [p.stem for p in paths]
    if len(set(stems)) != len(stems):
        raise InputError("two input files share a name; their output folders would collide",
                         file=paths[[stems.count(s) > 1 for s in stems].index(True)])
    converted = [(path, *convert(path, file_kind(path), params, args.up_axis)) for path in paths]
    out = Path(args.out)
    for path, tables, mcap, line in converted:  # everything was read: now write
        with atomic_directory(out / path.stem) as tmp:
            for name, (table, meta) in tables.items():
                write_parquet(table, tmp / name, metadata=meta)
            if not args.no_mcap:
                write_mcap(tmp / S.MCAP, obstacle_size=None, params=params, **mcap)
        print(f"{path}: {line} -> {out / path.stem}")
    return 0
