"""Per-link contact detection over time: distance to the nearest surface, speed, and a hysteresis state.

Everything here is vectorised numpy over the time axis of one link's contact
point (an (N, 3) array in the obstacle frame, NaN rows where no recording
covers the link).  The obstacle frame (DESIGN.md "Scene"): floor z = 0, the
obstacle an axis-aligned box x ∈ [0, depth], y ∈ [−width/2, width/2],
z ∈ [0, height]; its near face is x = 0.

The contact state:

- *enter* when the distance is below ``enter_distance_m`` and the speed below
  ``enter_speed_mps`` (a link is placed, not swept past);
- *exit* when the distance exceeds ``exit_distance_m`` or the speed exceeds
  ``exit_speed_mps`` (exit thresholds above the enter ones: hysteresis, so
  noise around one threshold does not chatter);
- otherwise, and wherever the point is missing, the state holds — so a gap
  in the recording never creates or ends a contact by itself;
- each contact's boundaries then move to where the point comes to rest and
  leaves it (settle_runs): the touchdown and the release, not the gates;
- runs shorter than ``min_duration_s`` are removed: first brief contacts,
  then brief releases between two contacts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from schemas.contacts import SURFACES

# Outward normal of each surface, in the order of schemas.contacts.SURFACES.
NORMALS = {
    "floor": (0.0, 0.0, 1.0),
    "obstacle_top": (0.0, 0.0, 1.0),
    "obstacle_front": (-1.0, 0.0, 0.0),
    "obstacle_back": (1.0, 0.0, 0.0),
    "obstacle_left": (0.0, 1.0, 0.0),
    "obstacle_right": (0.0, -1.0, 0.0),
}


@dataclass
class LinkContacts:
    """Contact detection result of one link, one entry per time sample."""

    distance_m: np.ndarray     # signed distance of the contact point to its nearest surface (NaN: not covered)
    surface: np.ndarray        # index into SURFACES of that surface (−1: not covered)
    speed_mps: np.ndarray      # speed of the (smoothed) contact point
    in_contact: np.ndarray     # bool
    rest_heights_m: list = field(default_factory=list)   # the rest offset of each rest episode (m)


def _box_faces(size):
    """Each box face as (name, lower corner, upper corner) of a flat axis-aligned rectangle."""
    depth, width, height = (float(v) for v in size)
    lo, hi = np.array([0.0, -width / 2, 0.0]), np.array([depth, width / 2, height])
    faces = []
    for name, axis, value in (("obstacle_top", 2, height), ("obstacle_front", 0, 0.0), ("obstacle_back", 0, depth),
                              ("obstacle_left", 1, width / 2), ("obstacle_right", 1, -width / 2)):
        a, b = lo.copy(), hi.copy()
        a[axis] = b[axis] = value
        faces.append((name, a, b))
    return faces, lo, hi


def surface_distance(points: np.ndarray, size) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of each point to the nearest surface and that surface's index in SURFACES.

    Box faces are bounded rectangles (a point beside the table is far from its
    top); a point inside the box gets minus its depth below the nearest face;
    the floor is the plane z = 0 (negative below it).
    """
    points = np.asarray(points, dtype=float)
    faces, lo, hi = _box_faces(size)
    dist = [points[:, 2]]                                     # floor
    for _name, a, b in faces:
        dist.append(np.linalg.norm(points - np.clip(points, a, b), axis=1))
    dist = np.stack(dist, axis=1)
    inside = np.all((points > lo) & (points < hi), axis=1)
    if inside.any():
        depth = np.stack([hi[2] - points[inside, 2], points[inside, 0], hi[0] - points[inside, 0],
                          hi[1] - points[inside, 1], points[inside, 1] - lo[1]], axis=1)
        dist[inside, 1:] = -depth
    nearest = np.argmin(np.abs(np.nan_to_num(dist, nan=np.inf)), axis=1)
    value = dist[np.arange(len(points)), nearest]
    missing = np.isnan(points).any(axis=1)
    value[missing] = np.nan
    nearest[missing] = -1
    return value, nearest


def surface_normals(surface: np.ndarray) -> np.ndarray:
    """(N, 3) outward normals for surface indices (NaN for −1)."""
    table = np.array([NORMALS[name] for name in SURFACES] + [(np.nan,) * 3])
    return table[np.asarray(surface)]


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over ``window`` samples that skips NaN (NaN where a window has no data)."""
    values = np.asarray(values, dtype=float)
    if window <= 1:
        return values.copy()
    valid = ~np.isnan(values)
    filled = np.where(valid, values, 0.0)
    zero = np.zeros((1,) + values.shape[1:])
    csum = np.concatenate([zero, np.cumsum(filled, axis=0)])
    ccount = np.concatenate([zero, np.cumsum(valid, axis=0, dtype=float)])
    n = len(values)
    start = np.clip(np.arange(n) - window // 2, 0, n)
    stop = np.clip(np.arange(n) + window - window // 2, 0, n)
    total = csum[stop] - csum[start]
    count = ccount[stop] - ccount[start]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / count
    out[~valid] = np.nan  # a missing sample stays missing: never invent data inside a gap
    return out


def speed(times: np.ndarray, points: np.ndarray, smooth_window_s: float) -> np.ndarray:
    """Speed of the contact point, from positions smoothed over ``smooth_window_s`` (NaN at gaps)."""
    times = np.asarray(times, dtype=float)
    if len(times) < 2:
        return np.zeros(len(times))
    dt = float(np.median(np.diff(times)))
    smooth = moving_average(points, max(1, int(round(smooth_window_s / dt))))
    velocity = np.gradient(smooth, times, axis=0)
    return np.linalg.norm(velocity, axis=1)


def normal_speed(times: np.ndarray, distance: np.ndarray, point_speed: np.ndarray, smooth_window_s: float
                 ) -> np.ndarray:
    """How fast the point approaches or leaves its nearest surface (m/s): |d distance / dt|, smoothed.

    A link that has landed may still slide along the surface (a hand, a knee
    on all fours) but no longer comes closer: touchdown and release are where
    this speed, not the point's whole speed, drops and rises.  Never above the
    point's own speed (a jump of the distance where another candidate becomes
    the lowest, or another surface the nearest, is no motion).
    """
    times = np.asarray(times, dtype=float)
    if len(times) < 2:
        return np.zeros(len(times))
    dt = float(np.median(np.diff(times)))
    smooth = moving_average(distance, max(1, int(round(smooth_window_s / dt))))
    with np.errstate(invalid="ignore"):
        return np.fmin(np.abs(np.gradient(smooth, times)), point_speed) if point_speed is not None else \
            np.abs(np.gradient(smooth, times))


def link_normal_speed(times, approach, candidates, size, params, rest_offset) -> np.ndarray:
    """The fastest approach or departure of the lowest point and of every other candidate touching the surface.

    A link is still only when all of it that touches is: a foot that rolls off
    heel first has started its release when the heel rises, though the ball,
    still the lowest point, leaves 0.1-0.15 s later.  A candidate touches while
    it is within ``touch_band_m`` of the surface, less the link's rest offset.
    """
    out = np.asarray(approach, dtype=float).copy()
    for track in candidates:
        d, _ = surface_distance(track, size)
        own = normal_speed(times, d, speed(times, track, params["smooth_window_s"]), params["smooth_window_s"])
        with np.errstate(invalid="ignore"):
            touching = (d - rest_offset) <= params["touch_band_m"]
        out = np.where(touching & (own > out), own, out)
    return out


def hysteresis(distance: np.ndarray, speed_: np.ndarray, params: dict, leave_speed: np.ndarray | None = None
               ) -> np.ndarray:
    """Contact state from enter/exit events; the state holds between events and through gaps.

    ``leave_speed`` (default ``speed_``) is the speed the exit gate reads: the
    speed away from the surface, so that a resting link that slides or pivots
    on it (a fist rolling, a knee dragged on all fours) is not released.
    """
    leave_speed = speed_ if leave_speed is None else leave_speed
    with np.errstate(invalid="ignore"):
        enter = (distance < params["enter_distance_m"]) & (speed_ < params["enter_speed_mps"])
        leave = (distance > params["exit_distance_m"]) | (leave_speed > params["exit_speed_mps"])
    leave &= ~enter
    event = np.where(enter, 1, np.where(leave, 0, -1))
    index = np.where(event >= 0, np.arange(len(event)), -1)
    last = np.maximum.accumulate(index) if len(index) else index
    return np.where(last >= 0, event[np.maximum(last, 0)] == 1, False)


def runs(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-length encoding: (start index, stop index exclusive, value) of each constant run."""
    state = np.asarray(state)
    if len(state) == 0:
        return np.array([], int), np.array([], int), state
    change = np.flatnonzero(state[1:] != state[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(state)]])
    return starts, stops, state[starts]


def drop_short_runs(times: np.ndarray, state: np.ndarray, value: bool, min_duration_s: float) -> np.ndarray:
    """Flip the interior runs of ``value`` that last less than ``min_duration_s``."""
    state = np.asarray(state, dtype=bool).copy()
    starts, stops, values = runs(state)
    for start, stop, v in zip(starts, stops, values):
        interior = start > 0 and stop < len(state)
        if v == value and interior and times[stop] - times[start] < min_duration_s:
            state[start:stop] = not value
    return state


def settle_runs(times: np.ndarray, state: np.ndarray, speed_: np.ndarray, params: dict) -> np.ndarray:
    """Move each contact's start to where the point has settled and its end to where it starts moving.

    The distance gate fires while the link is still arriving (and the exit
    gate once it is already lifting); the touchdown is when the point comes to
    rest, the release when it leaves rest.  Each boundary moves inwards to the
    start (end) of the first (last) stretch slower than ``settle_speed_mps``
    lasting ``settle_hold_s`` — a single slow sample of noise is no rest — by
    at most ``max_settle_shift_s``; a run that never settles keeps its boundaries.
    """
    state = np.asarray(state, dtype=bool).copy()
    with np.errstate(invalid="ignore"):
        slow = speed_ < params["settle_speed_mps"]
    slow_starts, slow_stops, slow_values = runs(slow)
    rests = [(a, b) for a, b, v in zip(slow_starts, slow_stops, slow_values)
             if v and times[b - 1] - times[a] >= params["settle_hold_s"]]
    max_shift = params["max_settle_shift_s"]
    starts, stops, values = runs(state)
    for start, stop, value in zip(starts, stops, values):
        inside = [(max(a, start), min(b, stop)) for a, b in rests if a < stop and b > start]
        if not value or not inside:
            continue
        first, last = inside[0][0], inside[-1][1] - 1
        if start > 0 and times[first] - times[start] <= max_shift:
            state[start:first] = False
        if stop < len(state) and times[stop - 1] - times[last] <= max_shift:
            state[last + 1:stop] = False
    return state


def rest_episodes(times: np.ndarray, smooth: np.ndarray, speed_: np.ndarray, params: dict, max_offset: float):
    """(start, stop) sample ranges where the point lies still within ``max_offset`` of a surface, long enough."""
    with np.errstate(invalid="ignore"):
        resting = (speed_ < params["rest_speed_mps"]) & (np.abs(smooth) < max_offset)
    starts, stops, values = runs(resting)
    return [(a, b) for a, b, v in zip(starts, stops, values)
            if v and times[b - 1] - times[a] >= params["min_duration_s"]]


def rest_offsets(times: np.ndarray, distance: np.ndarray, speed_: np.ndarray, params: dict,
                 max_offset: float | None = None) -> tuple[np.ndarray, list[float]]:
    """How far the tracked point sits above the surface while its link rests there (m), per rest.

    A skin marker rides 1–3 cm off the contact point; a model point carries the
    residual of the Xsens-to-obstacle alignment and of the body model; and one
    link rests at different heights in one take (a foot 2–4.4 cm, a fist that
    rolls, a knee on its patella or on its shin).  So each rest episode — a
    spell slower than ``enter_speed_mps`` closer than ``max_offset`` (default
    ``max_rest_offset_m``) lasting ``min_duration_s`` — gets its own height: a
    low quantile of its smoothed distance (the resting samples are the lowest,
    settling ones lie above).  Every sample takes the height of the nearest
    episode in time.  Returns the per-sample offsets (0 without any rest) and
    the episode heights.
    """
    per_sample, heights, _episodes = _rest_offsets(times, distance, speed_, params, max_offset)
    return per_sample, heights


def _rest_offsets(times, distance, speed_, params, max_offset=None):
    """rest_offsets and the rest episodes it read them from."""
    max_offset = params["max_rest_offset_m"] if max_offset is None else max_offset
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    smooth = moving_average(distance, max(1, int(round(params["smooth_window_s"] / dt))))
    episodes = rest_episodes(times, smooth, speed_, params, max_offset)
    if not episodes:
        return np.zeros(len(times)), [], []
    heights = [float(np.quantile(smooth[a:b][~np.isnan(smooth[a:b])], params["rest_quantile"])) for a, b in episodes]
    centres = np.array([(a + b - 1) / 2 for a, b in episodes])
    edges = (centres[1:] + centres[:-1]) / 2                      # halfway between episodes
    nearest = np.searchsorted(edges, np.arange(len(times)))
    return np.asarray(heights)[nearest], heights, episodes


def drop_restless_runs(times: np.ndarray, state: np.ndarray, episodes, min_rest_s: float) -> np.ndarray:
    """Remove the contacts during which the link never rests (no rest episode overlaps them ``min_rest_s``).

    A contact is a rest: a point that passes through the entry gate on its way
    (a swinging foot brushing past the table's front, a shin grazing its edge)
    and then hovers between the gates, or leaves, never lay still on the surface.
    """
    state = np.asarray(state, dtype=bool).copy()
    starts, stops, values = runs(state)
    for start, stop, value in zip(starts, stops, values):
        if not value:
            continue
        rested = sum(max(0, min(b, stop) - max(a, start)) for a, b in episodes)
        if rested == 0 or times[start + rested - 1] - times[start] < min_rest_s:
            state[start:stop] = False
    return state


def rest_offset(times: np.ndarray, distance: np.ndarray, speed_: np.ndarray, params: dict) -> float:
    """The median height of a link's rests (see rest_offsets); 0 without any rest."""
    _per_sample, heights = rest_offsets(times, distance, speed_, params)
    return float(np.median(heights)) if heights else 0.0


def detect_link(times: np.ndarray, points: np.ndarray, size, params: dict, *, offset: float | None = None,
                point_speed: np.ndarray | None = None, max_offset: float | None = None, candidates=None
                ) -> tuple[LinkContacts, float]:
    """Distance, surface, speed and debounced contact state of one link's tracked point.

    The distance is corrected by the point's rest offsets (estimated per rest
    here, within ``max_offset``, unless one ``offset`` is given), so a resting
    link reads about 0 whatever the point rides on.
    ``point_speed`` (NaN where unknown) replaces the speed derived from ``points``
    where given: the speed of the chosen candidate's own point.
    Returns the result and the median offset used.
    """
    distance, surface = surface_distance(points, size)
    link_speed = speed(times, points, params["smooth_window_s"])
    if point_speed is not None:
        link_speed = np.where(np.isnan(point_speed), link_speed, point_speed)
    episodes = None
    if offset is None:
        per_sample, heights, episodes = _rest_offsets(times, distance, link_speed, params, max_offset)
        distance = distance - per_sample
        offset = float(np.median(heights)) if heights else 0.0
    else:
        per_sample = offset
        distance, heights = distance - offset, [offset]
    approach = normal_speed(times, distance, link_speed, params["smooth_window_s"])
    state = hysteresis(distance, link_speed, params, approach)
    if candidates is not None:
        approach = link_normal_speed(times, approach, candidates, size, params, per_sample)
    state = settle_runs(times, state, approach, params)
    if episodes is not None:
        state = drop_restless_runs(times, state, episodes, params["min_contact_s"])
    state = drop_short_runs(times, state, True, params["min_contact_s"])
    state = drop_short_runs(times, state, False, params["min_duration_s"])
    return LinkContacts(distance, surface, link_speed, state, heights), offset
