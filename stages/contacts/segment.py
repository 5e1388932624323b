"""Cut a recording into contact stages: every change of the contact set starts a new stage.

Input: the time axis and one boolean contact state per link.  Changes of
different links within ``merge_interval_s`` of the first change of their
group form one transition, placed at the median time of its changes; a group
whose net effect leaves the contact set unchanged (a link briefly on and off
again) is no transition at all.  The window is not chained from change to
change: a real crawl moves hands, knees and feet one after another 50–100 ms
apart, and a chain would lump half a second of them into one transition
placed far from most of its changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ContactStage:
    index: int
    t_start: float
    t_end: float
    i_start: int               # first sample of the stage
    i_stop: int                # one past its last sample
    contacts: frozenset


def change_events(times: np.ndarray, states: dict[str, np.ndarray]) -> list[tuple[float, int, str]]:
    """(time, sample index, link) of every state change, in time order (ties by link name)."""
    events = []
    for link, state in states.items():
        state = np.asarray(state, dtype=bool)
        for i in np.flatnonzero(state[1:] != state[:-1]) + 1:
            events.append((float(times[i]), int(i), link))
    return sorted(events)


def group_events(events, merge_interval_s: float) -> list[list[tuple[float, int, str]]]:
    groups: list[list] = []
    for event in events:
        if groups and event[0] - groups[-1][0][0] < merge_interval_s:
            groups[-1].append(event)
        else:
            groups.append([event])
    return groups


def contact_set(states: dict[str, np.ndarray], i: int) -> frozenset:
    return frozenset(link for link, state in states.items() if state[i])


def segment(times: np.ndarray, states: dict[str, np.ndarray], merge_interval_s: float) -> list[ContactStage]:
    """The contact stages C0..Cn of a recording (at least one, even without any change)."""
    times = np.asarray(times, dtype=float)
    n = len(times)
    if n == 0:
        return []
    boundaries = []                                     # (sample index where the new set starts, its time)
    current = contact_set(states, 0)
    for group in group_events(change_events(times, states), merge_interval_s):
        after = contact_set(states, group[-1][1])
        if after == current:
            continue
        indices = sorted(i for _t, i, _link in group)
        i_mid = indices[(len(indices) - 1) // 2] if len(indices) % 2 else None
        t_mid = float(np.median([t for t, _i, _link in group]))
        i_start = i_mid if i_mid is not None else int(np.searchsorted(times, t_mid))
        boundaries.append((i_start, t_mid, after))
        current = after
    contact_stages = []
    starts = [(0, float(times[0]), contact_set(states, 0))] + boundaries
    for k, (i_start, t_start, contacts) in enumerate(starts):
        i_stop, t_end = (starts[k + 1][0], starts[k + 1][1]) if k + 1 < len(starts) else (n, float(times[-1]))
        contact_stages.append(ContactStage(k, t_start, t_end, i_start, max(i_stop, i_start), frozenset(contacts)))
    return contact_stages
