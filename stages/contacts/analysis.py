"""From per-link contact-point tracks to the three tables of the contacts stage.

Pure: numpy arrays and dicts in, pandas tables out (no file access), so the
whole chain detect -> tags -> segment -> priorities -> contact points runs in
tests on made-up tracks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from mcplan.errors import StageError
from schemas import LINKS
from schemas.contacts import CONTACT_POINTS_SCHEMA, SURFACES
from stages.contacts.detect import NORMALS, detect_link
from stages.contacts.priorities import ChainTable, transitions
from stages.contacts.sanity import check_no_contact, flickers, short_stages
from stages.contacts.segment import ContactStage, segment
from stages.contacts.tags import Tag, apply_tags


@dataclass
class LinkTrack:
    """Where one link's contact point is over time (obstacle frame) and which recording gave it."""

    points: np.ndarray     # (N, 3), NaN where no recording covers the link
    source: np.ndarray     # (N,) strings from schemas.contacts.SOURCES
    speed: np.ndarray | None = None      # (N,) speed of the chosen candidate's own point (NaN: derive it)
    candidate: np.ndarray | None = None  # (N,) which candidate point of the link is the lowest (None: one point)
    candidates: list | None = None       # every candidate's own track [(N, 3)] (None: one point)
    reference: np.ndarray | None = None  # (N, 3) where a stage's contact point is read (None: ``points``)


@dataclass
class Analysis:
    contacts: pd.DataFrame
    contact_stages: pd.DataFrame
    contact_points: pd.DataFrame
    offsets: dict          # link -> rest offset removed from its distances (m), the median over its rests
    rest_heights: dict = None      # link -> rest offset of each rest episode (m)
    candidates: dict = None        # link -> the candidate point most often in contact (None: a single point)
    short_stages: list = None      # sanity.short_stages
    flickers: list = None          # sanity.flickers


def _plane_value(surface: str, size) -> tuple[int, float]:
    """Axis and coordinate of a surface's plane."""
    depth, width, height = size
    return {"floor": (2, 0.0), "obstacle_top": (2, height), "obstacle_front": (0, 0.0), "obstacle_back": (0, depth),
            "obstacle_left": (1, width / 2), "obstacle_right": (1, -width / 2)}[surface]


def _check_coverage(tracks: dict[str, LinkTrack]) -> None:
    uncovered = [link for link in LINKS if link not in tracks or np.isnan(tracks[link].points).all()]
    if uncovered:
        raise StageError(f"no recording covers contact link(s) {', '.join(uncovered)}: neither an OptiTrack "
                         "marker nor an Xsens segment tracks them (see contacts.link_points)", stage="contacts")


def detect_all(times, tracks, size, params, tags):
    """Per link: the final state, surface names, distance, speed and tagged flags."""
    out, offsets = {}, {}
    for link in LINKS:
        spec = params.get("link_points", {}).get(link) or {}
        result, offset = detect_link(times, tracks[link].points, size, params, point_speed=tracks[link].speed,
                                     max_offset=spec.get("max_rest_offset_m"), candidates=tracks[link].candidates)
        surface = [SURFACES[i] if i >= 0 else None for i in result.surface]
        state, surface, tagged = apply_tags(times, link, result.in_contact, surface, tags)
        out[link] = {"in_contact": state, "surface": surface, "distance_m": result.distance_m,
                     "speed_mps": result.speed_mps, "tagged": tagged, "rest_heights_m": result.rest_heights_m}
        offsets[link] = offset
    return out, offsets


def contacts_table(times, tracks, detected) -> pd.DataFrame:
    frames = []
    for link in LINKS:
        d = detected[link]
        frames.append(pd.DataFrame({
            "time_s": times, "link": link, "in_contact": d["in_contact"], "surface": d["surface"],
            "distance_m": d["distance_m"], "speed_mps": d["speed_mps"], "source": tracks[link].source,
            "tagged": d["tagged"]}))
    table = pd.concat(frames, ignore_index=True)
    return table.sort_values(["time_s", "link"], kind="stable", key=_link_order).reset_index(drop=True)


def _link_order(column: pd.Series) -> pd.Series:
    return column.map(LINKS.index) if column.name == "link" else column


def contact_stage_surface(detected, link: str, stage: ContactStage) -> str | None:
    """The surface a link touches in a stage: the most frequent one over its in-contact samples."""
    names = [s for s, c in zip(detected[link]["surface"][stage.i_start:stage.i_stop],
                               detected[link]["in_contact"][stage.i_start:stage.i_stop]) if c and s]
    if not names:
        return None
    return max(sorted(set(names)), key=names.count)


def contact_point(times, track: LinkTrack, detected_link, stage: ContactStage, surface: str, size, margin_s: float):
    """Mean contact point of a link over a stage, projected onto its surface, with sample count and spread.

    The first and last ``margin_s`` of the stage are left out: the link is
    still settling there.  The tracked point is moved onto the surface plane
    (its height above it is the rest offset and noise, not the contact).
    """
    i = np.arange(stage.i_start, stage.i_stop)
    t = times[i]
    keep = (t >= stage.t_start + margin_s) & (t <= stage.t_end - margin_s)
    if keep.sum() < 1:
        keep = np.ones(len(i), bool)
    i = i[keep]
    where = track.points if track.reference is None else track.reference
    i = i[detected_link["in_contact"][i] & ~np.isnan(where[i]).any(axis=1)]
    if len(i) == 0:
        return None
    pts = where[i].copy()
    axis, value = _plane_value(surface, size)
    pts[:, axis] = value
    mean = pts.mean(axis=0)
    mean[axis] = value
    spread = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    return mean, len(i), spread


def analyse(times, tracks: dict[str, LinkTrack], size, params: dict, table: ChainTable,
            tags: list[Tag] = ()) -> Analysis:
    times = np.asarray(times, dtype=float)
    _check_coverage(tracks)
    detected, offsets = detect_all(times, tracks, size, params, list(tags))
    states = {link: detected[link]["in_contact"] for link in LINKS}
    contact_stages = segment(times, states, params["merge_interval_s"])
    check_no_contact(contact_stages, params, list(tags))
    rules = transitions([s.contacts for s in contact_stages], table, params["reference_order"])

    contact_stage_rows, point_rows = [], []
    for stage, rule in zip(contact_stages, rules):
        surfaces = [contact_stage_surface(detected, link, stage) for link in rule.contacts]
        contact_stage_rows.append({
            "contact_stage": stage.index, "t_start": stage.t_start, "t_end": stage.t_end,
            "contacts": list(rule.contacts), "surfaces": surfaces, "support": list(rule.support),
            "added": list(rule.added), "removed": list(rule.removed), "reference_link": rule.reference_link,
            "high": list(rule.high), "low": list(rule.low), "dominant": list(rule.dominant),
            "weights": list(rule.weights)})
        for link, surface in zip(rule.contacts, surfaces):
            if surface is None:
                continue
            found = contact_point(times, tracks[link], detected[link], stage, surface, size,
                                  params["point_margin_s"])
            if found is None:
                continue
            mean, count, spread = found
            normal = NORMALS[surface]
            point_rows.append({"contact_stage": stage.index, "link": link, "surface": surface,
                               "x": mean[0], "y": mean[1], "z": mean[2],
                               "nx": normal[0], "ny": normal[1], "nz": normal[2],
                               "samples": count, "spread_m": spread})
    points = pd.DataFrame(point_rows, columns=CONTACT_POINTS_SCHEMA.names)
    return Analysis(contacts_table(times, tracks, detected), pd.DataFrame(contact_stage_rows), points, offsets,
                    rest_heights={link: detected[link]["rest_heights_m"] for link in LINKS},
                    candidates={link: touching_candidate(tracks[link], states[link]) for link in LINKS},
                    short_stages=short_stages(contact_stages, params), flickers=flickers(times, states, params))


def touching_candidate(track: LinkTrack, in_contact: np.ndarray) -> str | None:
    """The candidate point of a link that is the lowest most often while the link is in contact."""
    if track.candidate is None:
        return None
    names = [name for name in track.candidate[np.asarray(in_contact, dtype=bool)] if name is not None]
    return max(sorted(set(names)), key=names.count) if names else None
