"""`mcplan inspect PATH`: a readable summary of an artifact, a stage folder, a demo output folder or a raw file."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pyarrow.parquet as pq

from mcplan.artifacts import MANIFEST, parquet_metadata, read_manifest
from mcplan.errors import InputError


def configure(parser) -> None:
    parser.add_argument("path", metavar="PATH", help="a .parquet / .mcap file, a stage folder or a demo output folder")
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
    if suffix in (".mvnx", ".csv"):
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
    """A stage may offer ``describe(folder) -> str`` for its own readable table (e.g. the contact stages)."""
    if not stage:
        return None
    try:
        module = importlib.import_module(f"stages.{stage}")
    except ModuleNotFoundError:
        return None
    describe = getattr(module, "describe", None)
    return describe(folder) if describe else None


def describe_raw(path: Path) -> str:
    try:
        module = importlib.import_module("stages.ingest")
    except ModuleNotFoundError:
        raise InputError("raw-file inspection needs the ingest stage", file=path) from None
    describe = getattr(module, "describe_raw", None)
    if describe is None:
        raise InputError("raw-file inspection is not available", file=path)
    return describe(path)
