"""Stage contacts: tag which body parts touch which surface, and cut the demonstration into contact stages.

Reads ingest's xsens_segments.parquet and/or markers.parquet (obstacle frame)
and, when present, the demo's tags.csv; writes contacts.parquet,
contact_stages.parquet, contact_points.parquet and contacts.mcap (schemas/contacts.py).

    tracks.py      each link's contact point over time (Xsens body model and/or skin markers)
    detect.py      distance to the nearest surface, speed, hysteresis contact state
    tags.py        manual overrides from tags.csv
    segment.py     contact-set changes -> contact stages C0..Cn
    sanity.py      no airborne stage; short stages and flickering contacts listed
    priorities.py  Csup, added/removed, reference link, priority table, soft weights
    analysis.py    the pure chain of the above, tracks in, tables out
    report.py      format_contact_stage_table (for `mcplan inspect`) and contacts.mcap
"""

from __future__ import annotations

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mcplan.errors import InputError, StageError
from schemas.contacts import (CONTACT_POINTS, CONTACT_POINTS_SCHEMA, CONTACT_STAGES, CONTACT_STAGES_SCHEMA, CONTACTS,
                              CONTACTS_SCHEMA, MCAP)
from schemas.ingest import MARKERS, XSENS_SEGMENTS
from stages.contacts.analysis import analyse
from stages.contacts.priorities import load_chain_table
from stages.contacts.report import format_contact_stage_table, write_mcap
from stages.contacts.tags import read_tags
from stages.contacts.tracks import Recordings, link_tracks

CONSUMES = {"ingest": (XSENS_SEGMENTS, MARKERS)}  # upstream stage -> the files of it this stage reads
RAW_INPUTS = ("scene.yaml",)
OPTIONAL_INPUTS = ("tags.csv",)
PARAM_SECTIONS = ("contacts",)

__all__ = ["run", "format_contact_stage_table", "analyse"]


def _read_optional(ctx, filename: str) -> pd.DataFrame | None:
    path = ctx.upstream_path("ingest", filename)
    if not path.is_file():
        return None
    try:
        return pq.read_table(path).to_pandas()
    except (OSError, pa.ArrowException) as exc:
        raise StageError(f"cannot read ingest artifact {filename}: {exc}", stage="contacts", file=path) from None


def _table(df: pd.DataFrame, schema: pa.Schema) -> pa.Table:
    return pa.Table.from_pandas(df[schema.names], schema=schema, preserve_index=False)


def _skin_markers(ctx) -> dict | None:
    """scene.yaml ``human.skin_markers`` (link -> marker name or list of names), checked."""
    markers = ctx.scene["human"].get("skin_markers")
    if markers is None:
        return None
    ok = isinstance(markers, dict) and all(
        isinstance(v, str) or (isinstance(v, list) and all(isinstance(x, str) for x in v)) for v in markers.values())
    if not ok:
        raise InputError("'human.skin_markers' must map links to a marker name or a list of names",
                         file=ctx.demo_dir / "scene.yaml")
    return markers


def run(ctx) -> dict:
    params = ctx.params
    human = ctx.scene["human"]
    size = [float(v) for v in human["obstacle"]["size"]]
    recordings = Recordings(_read_optional(ctx, XSENS_SEGMENTS), _read_optional(ctx, MARKERS))
    if recordings.segments is None and recordings.markers is None:
        raise StageError(f"ingest wrote neither {XSENS_SEGMENTS} nor {MARKERS}", stage="contacts")
    times, tracks = link_tracks(recordings, params, float(human["body_height"]), _skin_markers(ctx))
    tags_path = ctx.raw("tags.csv")
    tags = read_tags(tags_path) if tags_path else []
    result = analyse(times, tracks, size, params, load_chain_table(), tags)

    ctx.write_parquet(_table(result.contacts, CONTACTS_SCHEMA), CONTACTS)
    ctx.write_parquet(_table(result.contact_stages, CONTACT_STAGES_SCHEMA), CONTACT_STAGES,
                      rest_offsets_m={k: round(v, 6) for k, v in result.offsets.items()},
                      reference_order=list(params["reference_order"]))
    ctx.write_parquet(_table(result.contact_points, CONTACT_POINTS_SCHEMA), CONTACT_POINTS)
    states = {link: group["in_contact"].to_numpy()
              for link, group in result.contacts.groupby("link", sort=False)}
    write_mcap(ctx.out_dir / MCAP, times, tracks, states, result.contact_stages, size,
               params["mcap_rate_hz"], params["mcap_sphere_radius_m"], ctx.metadata())
    return {
        "contact_stages": len(result.contact_stages),
        "sequence": [_change(row) for _, row in result.contact_stages.iterrows()],
        "boundaries_s": [round(float(t), 4) for t in result.contact_stages["t_start"].iloc[1:]],
        "tagged": bool(tags),
        "links": {link: _link_summary(result, link) for link in result.offsets},
        "short_stages": result.short_stages,
        "flickers": result.flickers,
    }


def _link_summary(result, link: str) -> dict:
    """Which candidate point touched (None: the link has one point) and how high it rests, per rest."""
    return {"candidate": result.candidates[link], "rest_height_m": round(result.offsets[link], 4),
            "rest_heights_m": [round(h, 4) for h in result.rest_heights[link]]}


def _change(row) -> str:
    changes = [f"+{link}" for link in row["added"]] + [f"-{link}" for link in row["removed"]]
    return " ".join(changes) or "C0 " + " ".join(row["contacts"])
