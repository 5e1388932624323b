"""Human-readable views of the contacts stage: the stage table as text, and contacts.mcap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from mcplan.mcap_io import FoxgloveMcapWriter, color, pose, stamp, vec3
from schemas import LINKS
from schemas.contacts import TOPIC_CONTACT_STAGE, TOPIC_SCENE

SHORT = {"LFoot": "LF", "RFoot": "RF", "LHand": "LH", "RHand": "RH",
         "LElbow": "LE", "RElbow": "RE", "LKnee": "LK", "RKnee": "RK"}


def _links(values) -> str:
    values = list(values) if values is not None else []
    return " ".join(SHORT.get(v, v) for v in values) or "-"


def _changes(row, names=SHORT) -> str:
    parts = [f"+{names.get(v, v)}" for v in row["added"]] + [f"-{names.get(v, v)}" for v in row["removed"]]
    return " ".join(parts) or "(start)"


def _soft(row) -> str:
    riding = [f"{SHORT.get(link, link)}~{SHORT.get(dom, dom)}:{w:g}"
              for link, dom, w in zip(row["contacts"], row["dominant"], row["weights"]) if link != dom]
    return " ".join(riding) or "-"


def format_contact_stage_table(contact_stages: pd.DataFrame) -> str:
    """The table of contact_stages.parquet as aligned text: one line per stage, a legend below."""
    header = ["stage", "t_start", "t_end", "change", "contacts", "support", "ref", "high", "low", "soft"]
    rows = []
    for _, row in contact_stages.iterrows():
        rows.append([f"C{int(row['contact_stage'])}", f"{row['t_start']:.3f}", f"{row['t_end']:.3f}", _changes(row),
                     _links(row["contacts"]), _links(row["support"]),
                     SHORT.get(row["reference_link"], row["reference_link"] or "-"),
                     _links(row["high"]), _links(row["low"]), _soft(row)])
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(str(cell).ljust(w) for cell, w in zip(r, widths)).rstrip() for r in [header] + rows]
    legend = ", ".join(f"{s}={link}" for link, s in SHORT.items())
    lines.append(f"({legend}; support = Csup, high/low = dominant contacts by hard priority, "
                 "soft: link~dominant:weight)")
    return "\n".join(lines)


# --- contacts.mcap -------------------------------------------------------------------------

FRAME = "obstacle"
IN_CONTACT = color(0.9, 0.15, 0.1)
FREE = color(0.6, 0.6, 0.6, 0.6)


def _obstacle_entity(t: float, size) -> dict:
    depth, width, height = size
    return {"timestamp": stamp(t), "frame_id": FRAME, "id": "obstacle", "frame_locked": True,
            "cubes": [{"pose": pose((depth / 2, 0.0, height / 2)), "size": vec3(size),
                       "color": color(0.55, 0.4, 0.25, 0.5)}],
            "lines": [{"type": 2, "pose": pose(), "thickness": 0.01, "scale_invariant": False,
                       "points": [vec3(p) for p in ((-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0), (-2, -2, 0))],
                       "color": color(0.3, 0.3, 0.3)}]}


def _links_entity(t: float, points: dict, state: dict, radius: float) -> dict:
    spheres = []
    for link in LINKS:
        p = points[link]
        if np.isnan(p).any():
            continue
        spheres.append({"pose": pose(p), "size": vec3((2 * radius,) * 3),
                        "color": IN_CONTACT if state[link] else FREE})
    return {"timestamp": stamp(t), "frame_id": FRAME, "id": "contact_links", "frame_locked": True,
            "spheres": spheres}


def _contact_stage_entity(t: float, row, size) -> dict:
    text = f"C{int(row['contact_stage'])}: {' '.join(row['contacts']) or '(no contact)'}"
    change = _changes(row, names={})
    if change != "(start)":
        text += f"   [{change}]"
    return {"timestamp": stamp(t), "frame_id": FRAME, "id": "contact_stage", "frame_locked": True,
            "texts": [{"pose": pose((0.0, 0.0, size[2] + 1.2)), "billboard": True, "font_size": 0.08,
                       "scale_invariant": False, "color": color(1, 1, 1), "text": text}]}


def write_mcap(path: Path, times, tracks: dict, states: dict, contact_stages: pd.DataFrame, size,
               rate_hz: float, sphere_radius_m: float, metadata: dict) -> int:
    """contacts.mcap: the obstacle, each link's contact point (red in contact), and the stage as text."""
    times = np.asarray(times, dtype=float)
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    step = max(1, int(round(1.0 / (rate_hz * dt))))
    t0 = float(times[0]) if len(times) else 0.0
    messages = [(t0, 0, TOPIC_SCENE, {"entities": [_obstacle_entity(t0, size)]})]
    for _, row in contact_stages.iterrows():
        entity = _contact_stage_entity(row["t_start"], row, size)
        messages.append((float(row["t_start"]), 1, TOPIC_CONTACT_STAGE, {"entities": [entity]}))
    for i in range(0, len(times), step):
        points = {link: tracks[link].points[i] for link in LINKS}
        state = {link: bool(states[link][i]) for link in LINKS}
        messages.append((float(times[i]), 2, TOPIC_SCENE,
                         {"entities": [_links_entity(times[i], points, state, sphere_radius_m)]}))
    messages.sort(key=lambda m: (m[0], m[1]))      # log times in order, whatever the topic
    with FoxgloveMcapWriter(path, metadata=metadata) as writer:
        for t, _order, topic, message in messages:
            writer.write(topic, "foxglove.SceneUpdate", t, message)
    return len(messages)
