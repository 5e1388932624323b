"""Sanity of a contact sequence: a climbing person never flies, and contacts should not chatter.

- A contact stage with no contact at all lasting longer than ``max_no_contact_s``
  is a detection error (a missed hand or foot), not a jump: an InputError naming
  the span, unless tags.csv covers that span (someone looked at it and said so).
- Contact stages shorter than ``short_stage_s`` and contacts that flicker (a
  link released and back within ``flicker_gap_s``) are
  legal but suspicious: they are listed for the stage summary.
"""

from __future__ import annotations

import numpy as np

from mcplan.errors import InputError
from stages.contacts.detect import runs
from stages.contacts.segment import ContactStage
from stages.contacts.tags import Tag


def tagged_everywhere(tags: list[Tag], t_start: float, t_end: float) -> bool:
    """Whether the tag intervals (of any link) together cover [t_start, t_end]."""
    reached = t_start
    for tag in sorted(tags, key=lambda tag: tag.t_start):
        if tag.t_start > reached + 1e-9:
            break
        reached = max(reached, tag.t_end)
    return reached >= t_end - 1e-9


def check_no_contact(stages: list[ContactStage], params: dict, tags: list[Tag], file=None) -> None:
    """Raise on the first contact stage without any contact longer than ``max_no_contact_s`` not covered by tags."""
    limit = params["max_no_contact_s"]
    for stage in stages:
        long_enough = stage.t_end - stage.t_start > limit
        if not stage.contacts and long_enough and not tagged_everywhere(tags, stage.t_start, stage.t_end):
            raise InputError(
                f"contact stage C{stage.index} from {stage.t_start:.3f} s to {stage.t_end:.3f} s has no contact "
                f"for {stage.t_end - stage.t_start:.3f} s (more than contacts.max_no_contact_s = {limit} s): "
                "a climbing person is never airborne, so a contact was missed; tag it in tags.csv if it is "
                "right", file=file)


def short_stages(stages: list[ContactStage], params: dict) -> list[dict]:
    """The inner contact stages shorter than ``short_stage_s`` (the first and last are cut by the recording)."""
    return [{"contact_stage": s.index, "t_start": round(s.t_start, 4), "duration_s": round(s.t_end - s.t_start, 4)}
            for s in stages[1:-1] if s.t_end - s.t_start < params["short_stage_s"]]


def flickers(times: np.ndarray, states: dict[str, np.ndarray], params: dict) -> list[dict]:
    """Releases shorter than ``flicker_gap_s`` between two contacts of one link: (link, off, on)."""
    found = []
    for link, state in states.items():
        starts, stops, values = runs(np.asarray(state, dtype=bool))
        for start, stop, value in zip(starts, stops, values):
            inner = start > 0 and stop < len(state)
            if not value and inner and times[stop] - times[start] < params["flicker_gap_s"]:
                found.append({"link": link, "t_off": round(float(times[start]), 4),
                              "t_on": round(float(times[stop]), 4)})
    return sorted(found, key=lambda row: row["t_off"])
