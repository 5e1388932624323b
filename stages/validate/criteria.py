"""The validation criteria, as pure functions over logged arrays.

Every function takes numpy arrays sampled on the log's time axis (N samples)
and returns plain numbers, so each criterion can be checked with hand-made
values. Conventions of the arrays:

    base_pos (N, 3), base_quat (N, 4) w,x,y,z     simulated or planned base pose
    frame_pos (N, L, 3)                          contact frames, L = len(schemas.LINKS)
    slide_velocity (N, L, 3)                     the links' sliding velocities at their contacts (m/s)
    friction (N, L, 3)                           the friction force on each link's touching shape (N)
    shape_force (N, S, F)                        normal force (N) of robot shape s against surface f,
                                                 surfaces in the order of schemas.transitions.SURFACES
    self_force (N, S)                            normal force (N) robot shape s takes from other robot shapes
    torque (N, J), effort_limit (J,)             servo torques and their limits

``criterion(...)`` packs one result as validation.json stores it and
``verdict(...)`` names the failed ones.
"""

from __future__ import annotations

import numpy as np

from schemas.transitions import SURFACES

FLOOR = SURFACES.index("floor")

# Outward unit normal of every surface (robot obstacle frame: near face x = 0, left = +y).
SURFACE_NORMALS = np.array([{"floor": (0, 0, 1), "obstacle_top": (0, 0, 1), "obstacle_front": (-1, 0, 0),
                             "obstacle_back": (1, 0, 0), "obstacle_left": (0, 1, 0),
                             "obstacle_right": (0, -1, 0)}[name] for name in SURFACES], dtype=float)


# ------------------------------------------------------------------ packing

def criterion(value, threshold, comparison: str = "<=", unit: str = "", detail: dict | None = None) -> dict:
    """One criterion: passes when ``value <= threshold`` (or ``>=``). A value of None (nothing to
    measure, e.g. no planned contact at all) passes."""
    if comparison not in ("<=", ">="):
        raise ValueError(f"comparison must be '<=' or '>=', not {comparison!r}")
    if value is None:
        passed = True
    else:
        value = float(value)
        passed = value <= threshold if comparison == "<=" else value >= threshold
    out = {"value": None if value is None else round(value, 6), "threshold": float(threshold),
           "passed": bool(passed), "comparison": comparison, "unit": unit}
    if detail:
        out["detail"] = detail
    return out


def verdict(criteria: dict[str, dict]) -> tuple[str, list[str]]:
    failed = [name for name, result in criteria.items() if not result["passed"]]
    return ("fail" if failed else "pass"), failed


# ------------------------------------------------------------------ no fall

def quat_angle_deg(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Rotation angle (deg) between orientations given as (N, 4) w,x,y,z quaternions."""
    q_a = q_a / np.linalg.norm(q_a, axis=-1, keepdims=True)
    q_b = q_b / np.linalg.norm(q_b, axis=-1, keepdims=True)
    dot = np.clip(np.abs(np.sum(q_a * q_b, axis=-1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dot))


def base_deviation(base_pos, base_quat, plan_pos, plan_quat) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: distance (m) and rotation angle (deg) of the simulated base from the planned one."""
    distance = np.linalg.norm(np.asarray(base_pos) - np.asarray(plan_pos), axis=-1)
    return distance, quat_angle_deg(np.asarray(base_quat, float), np.asarray(plan_quat, float))


def trunk_force(shape_force: np.ndarray, trunk_shapes: list[int]) -> np.ndarray:
    """Per sample: the largest force any trunk shape takes from floor or obstacle (N)."""
    if not trunk_shapes:
        return np.zeros(len(shape_force))
    return shape_force[:, trunk_shapes, :].sum(axis=2).max(axis=1)


# ------------------------------------------------------------------ contact fidelity

def window_mask(time_s: np.ndarray, centre_s: float, width_s: float) -> np.ndarray:
    """Samples within width/2 of centre; at least the sample nearest to it."""
    mask = np.abs(time_s - centre_s) <= width_s / 2 + 1e-9
    if not mask.any():
        mask[np.argmin(np.abs(time_s - centre_s))] = True
    return mask


def stage_fidelity(shape_force: np.ndarray, frame_pos: np.ndarray, mask: np.ndarray, planned: list[dict],
                   link_shapes: dict[int, int]) -> dict:
    """Planned contacts of one stage, averaged over the samples in ``mask``.

    ``planned``: [{"link": l (index into LINKS), "surface": f (index into SURFACES), "point": (3,)}];
    ``link_shapes``: link index -> its touching shape index. Returns per planned contact the mean
    normal force against the planned surface, the mean distance of the contact frame from the
    planned point and the surface the shape pushes on most; and per other shape its mean force.
    """
    force = shape_force[mask].mean(axis=0)  # (S, F)
    contacts = []
    for entry in planned:
        shape = link_shapes[entry["link"]]
        distance = np.linalg.norm(frame_pos[mask, entry["link"]] - np.asarray(entry["point"]), axis=-1)
        contacts.append({"link": entry["link"], "surface": entry["surface"],
                         "force_n": float(force[shape, entry["surface"]]),
                         "distance_m": float(distance.mean()),
                         "touching_surface": int(np.argmax(force[shape])) if force[shape].max() > 0 else -1})
    allowed = {link_shapes[e["link"]] for e in planned}
    unplanned = {s: float(force[s].sum()) for s in range(force.shape[0]) if s not in allowed and force[s].sum() > 0}
    return {"contacts": contacts, "unplanned": unplanned}


def strongest_self_contact(self_force: np.ndarray) -> tuple[float, int, list[int]]:
    """(force, sample, shapes) of the strongest self-contact of the run: the largest normal force any
    shape takes from the others, and every shape in self-contact at that sample. A self-contact is never
    planned, so the whole run counts, not only the mid-holds."""
    if self_force.size == 0 or self_force.max() <= 0:
        return 0.0, -1, []
    sample = int(np.argmax(self_force.max(axis=1)))
    return float(self_force[sample].max()), sample, [int(s) for s in np.flatnonzero(self_force[sample] > 0)]


# ------------------------------------------------------------------ final state

def final_floor_force(shape_force: np.ndarray, final_mask: np.ndarray, allowed_shapes: set[int]) -> float:
    """Largest floor force (N) during the final hold on a shape that has no planned floor contact."""
    if not final_mask.any():
        return 0.0
    floor = shape_force[final_mask][:, :, FLOOR]
    others = [s for s in range(floor.shape[1]) if s not in allowed_shapes]
    return float(floor[:, others].max()) if others else 0.0


def base_drift(base_pos: np.ndarray, final_mask: np.ndarray) -> float:
    """Largest displacement (m) of the base from where it was when the final hold began."""
    held = np.asarray(base_pos)[final_mask]
    if len(held) == 0:
        return 0.0
    return float(np.linalg.norm(held - held[0], axis=1).max())


# ------------------------------------------------------------------ slip, tracking, torques

def contact_phases(active: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) sample ranges where a boolean series is True."""
    padded = np.concatenate([[False], np.asarray(active, bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2]))


def touching_runs(touching: np.ndarray, max_gap: int) -> list[tuple[int, int]]:
    """[start, end) runs of touching samples; runs separated by at most ``max_gap`` samples are one run
    (a contact that chatters keeps its reference, one lifted and placed again gets a new one)."""
    runs = []
    for start, end in contact_phases(touching):
        if runs and start - runs[-1][1] <= max_gap:
            runs[-1] = (runs[-1][0], end)
        else:
            runs.append((start, end))
    return runs


def phase_slip(frame_pos: np.ndarray, surface_force: np.ndarray, touch_n: float, max_gap: int = 0) -> float:
    """Tangential slide (m) of one contact over one contact phase.

    ``frame_pos`` (n, 3) and ``surface_force`` (n, F) cover the phase; ``frame_pos`` is a track of the
    contact: the integrated sliding velocity at the link's contacts (the support-slip criterion), or a
    frame fixed on the link (its travel, which includes rolling and pivoting). The reference is the track's
    position at the first sample where it pushes with more than ``touch_n``; the slide is measured
    in the plane of the surface it pushed on most there, over the samples where it still pushes
    (sinking into the soft contact or lifting off is no slip). A break in touching longer than
    ``max_gap`` samples starts a new reference.
    """
    touching = surface_force.sum(axis=1) > touch_n
    worst = 0.0
    for start, end in touching_runs(touching, max_gap):
        normal = SURFACE_NORMALS[int(np.argmax(surface_force[start]))]
        rows = np.flatnonzero(touching[start:end]) + start
        offset = frame_pos[rows] - frame_pos[start]
        tangential = offset - np.outer(offset @ normal, normal)
        worst = max(worst, float(np.linalg.norm(tangential, axis=1).max()))
    return worst


def integrated(velocity: np.ndarray, dt: float) -> np.ndarray:
    """Positions (N, ...) from velocities sampled every dt, 0 at the first sample; the velocity of a sample
    holds until the next one (the rectangle rule at the log rate)."""
    out = np.zeros_like(velocity)
    out[1:] = np.cumsum(velocity[:-1], axis=0) * dt
    return out


def runs_of(*labels: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) sample ranges over which every label series (N,) keeps its value: the plan's phases
    when given its stage and phase per sample."""
    n = len(labels[0])
    if n == 0:
        return []
    changes = np.zeros(n - 1, bool)
    for label in labels:
        label = np.asarray(label)
        changes |= label[1:] != label[:-1]
    starts = np.concatenate([[0], np.flatnonzero(changes) + 1])
    return list(zip(starts.tolist(), np.append(starts[1:], n).tolist()))


def contact_set_phases(planned_active: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) sample ranges over which the planned contact set (N, L) stays the same: the contact
    phases of the plan. A stage's hold and its transition's shift share one; a lift or a place starts
    the next."""
    return runs_of(*np.asarray(planned_active, bool).T)


def support_slip(track: np.ndarray, link_force: np.ndarray, planned_active: np.ndarray, touch_n: float,
                 max_gap: int = 0, whole_hold: bool = False) -> tuple[np.ndarray, list]:
    """Per link: the largest slip (m) over the contact phases in which it is planned to touch, and that
    phase's [start, end) samples (None for a link never planned to touch).

    ``link_force`` (N, L, F): force of each link's touching shape per surface; ``planned_active``
    (N, L): the link is in the planned contact set. With ``whole_hold`` a link's phase is instead its
    whole uninterrupted planned contact, across the phases of the other links (the slip accumulated
    while it is held).
    """
    links = planned_active.shape[1]
    set_phases = contact_set_phases(planned_active)
    worst, where = np.zeros(links), [None] * links
    for link in range(links):
        phases = (contact_phases(planned_active[:, link]) if whole_hold
                  else [(a, b) for a, b in set_phases if planned_active[a, link]])
        for start, end in phases:
            slip = phase_slip(track[start:end, link], link_force[start:end, link], touch_n, max_gap)
            if where[link] is None or slip > worst[link]:
                worst[link], where[link] = slip, (start, end)
    return worst, where


def at_friction_limit(friction: np.ndarray, link_force: np.ndarray, touch_n: float, mu: float,
                      ratio: float) -> np.ndarray:
    """(N, L) bool: the link touches (normal force above ``touch_n``) with a friction force of at least
    ``ratio`` x mu x its normal force: where it is sliding, or about to.

    ``friction`` (N, L, 3); ``link_force`` (N, L) the normal force of the link's touching shape.
    """
    return (np.linalg.norm(friction, axis=2) >= ratio * mu * link_force) & (link_force > touch_n)


def friction_limit_time(limited: np.ndarray, planned_active: np.ndarray, dt: float) -> np.ndarray:
    """Per link: the time (s) its planned contact spent at the friction limit (``limited``, at_friction_limit)."""
    return (limited & planned_active).sum(axis=0) * dt


def slip_split(velocity: np.ndarray, limited: np.ndarray, link_force: np.ndarray, touch_n: float,
               phases: list, dt: float, max_gap: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per link, over its slip phase (``phases``, support_slip's): the slip of the sliding velocity
    ``velocity`` (N, L, 3) integrated only over the samples at the friction limit (``limited``: sliding,
    Coulomb), and only over those below it (the creep of soft contacts under a static tangential load).
    Both are phase_slip measures, so they need not add up to the slip itself."""
    at_limit = integrated(velocity * limited[..., None], dt)
    below = integrated(velocity * ~limited[..., None], dt)
    sliding, creeping = np.zeros(len(phases)), np.zeros(len(phases))
    for link, phase in enumerate(phases):
        if phase is not None:
            start, end = phase
            force = link_force[start:end, link]
            sliding[link] = phase_slip(at_limit[start:end, link], force, touch_n, max_gap)
            creeping[link] = phase_slip(below[start:end, link], force, touch_n, max_gap)
    return sliding, creeping


def largest_slides(track: np.ndarray, link_force: np.ndarray, planned_active: np.ndarray, touch_n: float,
                   runs: list[tuple[int, int]], count: int, max_gap: int = 0) -> list[tuple[float, int, int, int]]:
    """Where the slip was made: the support slip (phase_slip of ``track``) of every link planned to touch
    at the start of each of ``runs`` (the plan's phases: a shift, a lift, a hold...), measured within that
    run alone; the ``count`` largest as (slip m, start, end, link), largest first."""
    found = []
    for start, end in runs:
        for link in np.flatnonzero(planned_active[start]):
            slip = phase_slip(track[start:end, link], link_force[start:end, link], touch_n, max_gap)
            if slip > 0.0:
                found.append((slip, start, end, int(link)))
    found.sort(key=lambda item: (-item[0], item[1], item[3]))
    return found[:count]


def tracking_error(frame_pos: np.ndarray, plan_frame_pos: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean distance (m) of the contact frames from their planned positions: overall and per link."""
    distance = np.linalg.norm(frame_pos - plan_frame_pos, axis=-1)  # (N, L)
    return float(distance.mean()), distance.mean(axis=0)


def saturation_fraction(torque: np.ndarray, effort_limit: np.ndarray, ratio: float) -> np.ndarray:
    """Per joint: the fraction of samples at which |torque| reaches ``ratio`` x its effort limit."""
    return (np.abs(torque) >= ratio * np.asarray(effort_limit)[None, :]).mean(axis=0)
