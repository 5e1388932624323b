"""Limits: inequalities on the velocity v, applied in every priority level.

A limit gives the rows of  G v <= h  for one step of length dt at the
current kinematics (`compute_qp_inequalities(kin, dt) -> Constraint`), empty
when it does not bind.  Limits that are boxes on v (`BoxLimit`) also give
their bounds lb <= v <= ub directly: the solver hands those to the QP as
simple bounds, which DAQP treats much faster than rows.

- ConfigurationLimit  position limits q_min <= q <= q_max of the vector joints
                      (revolute, prismatic, composites of them):
                      a joint may cover at most `gain` of its remaining range per
                      step,  gain (q_min - q) / dt <= v <= gain (q_max - q) / dt
                      (gain 1: it may stop at the limit in one step; smaller: it
                      slows down exponentially towards it); a joint already past
                      a limit may stay there or come back;
- VelocityLimit       |v_i| <= v_max,i, and one speed bound on the free-flyer;
- CollisionDamper     velocity dampers on shape distances (below).

Velocity damper (the thesis's collision avoidance, eq. 4.16, written with
the current distance d instead of the influence distance): for a pair with
d < delta_i,

    d' = n . (J_p1 - J_p2) v  >=  -epsilon (d - delta_s) / dt

so the pair may approach at most the fraction epsilon of its remaining
distance to delta_s per step, and moves apart when closer than delta_s.
The same form with delta_s = -allowed_penetration (always active) is the
unilateral non-penetration of a contact link's touching shape: it may touch
its surface and sink at most `allowed_penetration` (`non_penetration`).
A CollisionDamper evaluates several named groups of pairs (self-collision,
obstacles, contacts, ...), each with its own DamperSettings, in one pass.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin

from stages.ik.collision import CollisionModel, Distances
from stages.ik.kinematics import Kinematics

SPEED_CAP = 1e6  # a model's "unlimited" velocity limit is replaced by this (rad/s, m/s)


@dataclass
class Constraint:
    """G v <= h; None for a limit that does not bind at this configuration."""

    G: np.ndarray | None = None
    h: np.ndarray | None = None

    @property
    def inactive(self) -> bool:
        return self.G is None or len(self.G) == 0


class Limit:
    """Base: subclasses implement `compute_qp_inequalities`."""

    def compute_qp_inequalities(self, kin: Kinematics, dt: float) -> Constraint:
        raise NotImplementedError


class BoxLimit(Limit):
    """A limit that is a box on the velocity; its rows are those of the box's finite sides."""

    def velocity_bounds(self, kin: Kinematics, dt: float) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def compute_qp_inequalities(self, kin, dt):
        lower, upper = self.velocity_bounds(kin, dt)
        eye = np.eye(len(lower))
        up, low = np.isfinite(upper), np.isfinite(lower)
        if not (up.any() or low.any()):
            return Constraint()
        return Constraint(np.vstack([eye[up], -eye[low]]), np.concatenate([upper[up], -lower[low]]))


def vector_joints(model: pin.Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q indices, v indices) of the joints whose configuration is a vector (nq == nv: revolute, prismatic,
    composites of them), coordinate by coordinate, and the velocity indices of every other joint (the
    free-flyer)."""
    q_idx, v_idx, other_v = [], [], []
    for joint in model.joints[1:]:
        if joint.nq == joint.nv:
            q_idx.extend(range(joint.idx_q, joint.idx_q + joint.nq))
            v_idx.extend(range(joint.idx_v, joint.idx_v + joint.nv))
        else:
            other_v.extend(range(joint.idx_v, joint.idx_v + joint.nv))
    return np.array(q_idx, int), np.array(v_idx, int), np.array(other_v, int)


class ConfigurationLimit(BoxLimit):
    """Position limits of the vector joints as velocity bounds for one step (see the module docstring).

    lower, upper: nq, default the model's limits (a phase may narrow or widen them: any bounds);
    gain in (0, 1]: the fraction of the remaining range a joint may cover per step.
    """

    def __init__(self, model: pin.Model, lower: np.ndarray | None = None, upper: np.ndarray | None = None,
                 gain: float = 1.0):
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"configuration limit gain {gain} must be in (0, 1]")
        self.model = model
        self.lower = np.array(model.lowerPositionLimit if lower is None else lower, float)
        self.upper = np.array(model.upperPositionLimit if upper is None else upper, float)
        self.gain = float(gain)
        self.q_idx, self.v_idx, _ = vector_joints(model)

    def velocity_bounds(self, kin, dt):
        lb, ub = np.full(self.model.nv, -np.inf), np.full(self.model.nv, np.inf)
        q_now = kin.q[self.q_idx]
        lb[self.v_idx] = np.minimum(self.gain * (self.lower[self.q_idx] - q_now) / dt, 0.0)
        ub[self.v_idx] = np.maximum(self.gain * (self.upper[self.q_idx] - q_now) / dt, 0.0)
        return lb, ub

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Remove the QP's tolerance-sized overshoot of a position limit (<= 1e-6 rad)."""
        q = q.copy()
        q[self.q_idx] = np.clip(q[self.q_idx], self.lower[self.q_idx], self.upper[self.q_idx])
        return q

    def violation(self, q: np.ndarray) -> float:
        """rad, the largest excess of a limit (0 within)."""
        qa = q[self.q_idx]
        return float(max(0.0, np.max(self.lower[self.q_idx] - qa), np.max(qa - self.upper[self.q_idx])))


class VelocityLimit(BoxLimit):
    """|v| <= velocity_limit (nv, default the model's, capped at SPEED_CAP), the free-flyer's coordinates
    bounded by `base_velocity_limit` (m/s and rad/s)."""

    def __init__(self, model: pin.Model, velocity_limit: np.ndarray | None = None,
                 base_velocity_limit: float = 2.0):
        vmax = np.array(model.velocityLimit if velocity_limit is None else velocity_limit, float)
        self.vmax = np.minimum(vmax, SPEED_CAP)
        self.vmax[vector_joints(model)[2]] = base_velocity_limit

    def velocity_bounds(self, kin, dt):
        return -self.vmax, self.vmax.copy()


@dataclass(frozen=True)
class DamperSettings:
    influence_distance: float = 0.05   # delta_i, m: rows only for pairs closer than this
    safety_distance: float = 0.01      # delta_s, m
    gain: float = 0.5                  # epsilon, -


@dataclass(frozen=True)
class PairGroup:
    """Pairs of one CollisionModel damped alike; `name` labels them in distance reports."""

    name: str
    pairs: tuple
    settings: DamperSettings


def self_collision(collision: CollisionModel, settings: DamperSettings) -> PairGroup:
    return PairGroup("self", tuple(collision.self_pairs), settings)


def obstacle_avoidance(pairs, settings: DamperSettings, name: str = "obstacle") -> PairGroup:
    return PairGroup(name, tuple(tuple(p) for p in pairs), settings)


def non_penetration(pairs, allowed_penetration: float, gain: float) -> PairGroup:
    """Touching shapes against their surfaces: always active, may sink at most `allowed_penetration`."""
    return PairGroup("contact", tuple(tuple(p) for p in pairs),
                     DamperSettings(influence_distance=np.inf, safety_distance=-allowed_penetration, gain=gain))


class CollisionDamper(Limit):
    """Velocity-damper rows for groups of pairs of one CollisionModel, evaluated in one pass."""

    def __init__(self, collision: CollisionModel, groups: Sequence[PairGroup]):
        self.collision = collision
        self.group_names = tuple(dict.fromkeys(g.name for g in groups))
        pairs = [p for g in groups for p in g.pairs]
        self._plan = collision.plan(pairs)
        self.pairs = self._plan.names
        self.group_of = np.array([g.name for g in groups for _ in g.pairs], dtype=object)
        self.influence = np.array([g.settings.influence_distance for g in groups for _ in g.pairs], float)
        self.safety = np.array([g.settings.safety_distance for g in groups for _ in g.pairs], float)
        self.gain = np.array([g.settings.gain for g in groups for _ in g.pairs], float)

    # -- configuration ------------------------------------------------------------------------
    def set_safety_distance(self, pairs, distance: float) -> None:
        """A safety distance of its own for some pairs (e.g. shapes next to a touching shape)."""
        chosen = {tuple(p) for p in pairs}
        self.safety[[k for k, p in enumerate(self.pairs) if p in chosen]] = distance

    def relax_to(self, kin: Kinematics, floors: dict[str, float]) -> None:
        """Lower the safety distance of every pair of the groups named in `floors` that is closer than it at
        `kin` to that distance, but not below `floors[group]`: a damper that demanded the whole safety
        distance of a pair starting inside it would push everything else aside (held contacts included)."""
        nearest = self.pair_minimum(kin)
        floor = np.array([floors.get(g, np.nan) for g in self.group_of], float)
        closer = ~np.isnan(floor) & (nearest < self.safety)
        self.safety[closer] = np.minimum(np.maximum(nearest[closer] - 1e-7, floor[closer]), self.safety[closer])

    # -- distances ------------------------------------------------------------------------------
    def measure(self, kin: Kinematics, cull: bool = True) -> Distances:
        """Distances of every pair; with `cull`, FCL pairs beyond their influence distance are skipped."""
        self.collision.place(kin)
        return self._plan.evaluate(self.influence if cull else np.inf)

    def pair_minimum(self, kin: Kinematics) -> np.ndarray:
        """Every pair's smallest distance (over its rows), in the order of `pairs`; inf without rows."""
        every = self.measure(kin, cull=False)
        nearest = np.full(len(self.pairs), np.inf)
        np.minimum.at(nearest, every.index, every.distance)
        return nearest

    def guaranteed(self, before: np.ndarray) -> np.ndarray:
        """Per pair, the distance a step that obeys the rows keeps to first order: its distance before the
        step, or its safety distance when farther than that (the rows let it approach down to it)."""
        return np.minimum(before, self.safety)

    def distances(self, kin: Kinematics) -> dict[str, Distances]:
        """Every pair's distance (no culling), by group."""
        every = self.measure(kin, cull=False)
        labels = self.group_of[every.index]
        return {name: every.subset(labels == name) for name in self.group_names}

    # -- rows -----------------------------------------------------------------------------------
    def compute_qp_inequalities(self, kin, dt):
        """G v <= h for the pairs inside their influence distance (and every always-active pair)."""
        every = self.measure(kin)
        near = (every.distance < self.influence[every.index]) & every.normal.any(axis=1)
        if not near.any():
            return Constraint()
        active = every.subset(near)
        G = -self.collision.distance_jacobians(kin, active)
        return Constraint(G, self.gain[active.index] * (active.distance - self.safety[active.index]) / dt)


def robot_damper(collision: CollisionModel, self_settings: DamperSettings = DamperSettings(),
                 obstacle_settings: DamperSettings = DamperSettings(), contact_pairs=(),
                 allowed_penetration: float = 0.005, contact_gain: float = 0.5,
                 check_self: bool = True) -> CollisionDamper:
    """The usual damper of a robot in a scene: self-collision pairs, obstacle avoidance for every obstacle
    pair, and non-penetration instead for `contact_pairs` (a contact link's touching shape against the
    surface it is placed on)."""
    contact = {tuple(p) for p in contact_pairs}
    groups = [self_collision(collision, self_settings) if check_self else PairGroup("self", (), self_settings),
              obstacle_avoidance([p for p in collision.obstacle_pairs if p not in contact], obstacle_settings),
              non_penetration([p for p in collision.obstacle_pairs if p in contact], allowed_penetration,
                              contact_gain)]
    return CollisionDamper(collision, groups)
