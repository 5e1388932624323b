"""Manual contact tags: an optional tags.csv in the demo folder overrides the automatic states.

Format (header required; blank lines and lines starting with # are ignored):

    t_start,t_end,link,state,surface
    2.10,4.00,LHand,contact,obstacle_top
    4.00,9.99,LHand,free,

- ``t_start``, ``t_end``: seconds on the stage's time axis (t_end ≥ t_start), inclusive;
- ``link``: one of schemas.LINKS;
- ``state``: ``contact`` (also 1, true, on, in) or ``free`` (also 0, false, off, out);
- ``surface``: one of schemas.contacts.SURFACES, or empty (a tagged contact
  then keeps the automatically found nearest surface).

Later lines win where intervals overlap.  Any malformed line is an InputError
naming the file and line.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mcplan.errors import InputError
from schemas import LINKS
from schemas.contacts import SURFACES

COLUMNS = ("t_start", "t_end", "link", "state", "surface")
CONTACT_WORDS = {"contact", "1", "true", "on", "in"}
FREE_WORDS = {"free", "0", "false", "off", "out"}


@dataclass(frozen=True)
class Tag:
    t_start: float
    t_end: float
    link: str
    in_contact: bool
    surface: str | None
    line: int


def _number(text: str, name: str, path: Path, line: int) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{name} must be a number of seconds, got {text!r}", file=path, line=line) from None
    if not np.isfinite(value):
        raise InputError(f"{name} must be finite, got {text!r}", file=path, line=line)
    return value


def _parse_row(row: dict, path: Path, line: int) -> Tag:
    t_start = _number(row["t_start"].strip(), "t_start", path, line)
    t_end = _number(row["t_end"].strip(), "t_end", path, line)
    if t_end < t_start:
        raise InputError(f"t_end {t_end} is before t_start {t_start}", file=path, line=line)
    link = row["link"].strip()
    if link not in LINKS:
        raise InputError(f"unknown link {link!r} (links: {', '.join(LINKS)})", file=path, line=line)
    word = row["state"].strip().lower()
    if word not in CONTACT_WORDS | FREE_WORDS:
        raise InputError(f"state must be 'contact' or 'free', got {row['state']!r}", file=path, line=line)
    surface = (row.get("surface") or "").strip() or None
    if surface is not None and surface not in SURFACES:
        raise InputError(f"unknown surface {surface!r} (surfaces: {', '.join(SURFACES)})", file=path, line=line)
    return Tag(t_start, t_end, link, word in CONTACT_WORDS, surface, line)


def read_tags(path: Path) -> list[Tag]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read: {exc}", file=path) from None
    numbered = [(n, raw) for n, raw in enumerate(text.splitlines(), start=1)
                if raw.strip() and not raw.lstrip().startswith("#")]
    if not numbered:
        raise InputError(f"empty; expected a header {','.join(COLUMNS)}", file=path, line=1)
    header_line, header = numbered[0]
    names = [cell.strip() for cell in next(csv.reader([header]))]
    missing = [c for c in COLUMNS[:4] if c not in names]
    if missing:
        raise InputError(f"header lacks column(s) {', '.join(missing)}; expected {','.join(COLUMNS)}",
                         file=path, line=header_line)
    tags = []
    for line, raw in numbered[1:]:
        cells = next(csv.reader([raw]))
        if len(cells) > len(names) or len(cells) < 4:
            raise InputError(f"expected {len(names)} cells, got {len(cells)}", file=path, line=line)
        row = dict(zip(names, cells + [""] * (len(names) - len(cells))))
        tags.append(_parse_row(row, path, line))
    return tags


def apply_tags(times: np.ndarray, link: str, in_contact: np.ndarray, surface: list, tags: list[Tag]):
    """Override one link's state and surface inside its tagged intervals; returns (state, surface, tagged)."""
    state = np.asarray(in_contact, dtype=bool).copy()
    surface = list(surface)
    tagged = np.zeros(len(times), dtype=bool)
    for tag in tags:
        if tag.link != link:
            continue
        inside = (times >= tag.t_start) & (times <= tag.t_end)
        state[inside] = tag.in_contact
        tagged |= inside
        if tag.in_contact and tag.surface is not None:
            for i in np.flatnonzero(inside):
                surface[i] = tag.surface
    return state, surface, tagged
