"""Constraints on the velocity v, shared by every priority level.

Two kinds:

- bounds  lb <= v <= ub   joint position limits turned into velocity bounds
  for one step of length dt, intersected with the velocity limits; the
  free-flyer gets a plain speed bound;
- rows    G v <= h        velocity dampers on shape distances.

Velocity damper (the thesis's collision avoidance, eq. 4.16, written with
the current distance d instead of the influence distance): for a pair with
d < delta_i,

    d' = n . (J_p1 - J_p2) v  >=  -epsilon (d - delta_s) / dt

so the pair may approach at most the fraction epsilon of its remaining
distance to delta_s per step, and moves apart when closer than delta_s.
The same form with delta_s = -allowed_penetration (always active) is the
unilateral non-penetration of a contact link's touching shape: it may touch
its surface and sink at most `allowed_penetration`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from stages.ik.collision import CollisionModel, Distances
from stages.ik.kinematics import Kinematics


@dataclass
class JointBounds:
    """Velocity bounds from position limits, velocity limits and a base speed bound."""

    model: pin.Model
    lower: np.ndarray | None = None            # nq, defaults to the model's limits
    upper: np.ndarray | None = None
    velocity_limit: np.ndarray | None = None   # nv
    base_velocity_limit: float = 2.0           # m/s and rad/s on the free-flyer

    def __post_init__(self):
        model = self.model
        self.lower = np.array(model.lowerPositionLimit if self.lower is None else self.lower, float)
        self.upper = np.array(model.upperPositionLimit if self.upper is None else self.upper, float)
        vmax = np.array(model.velocityLimit if self.velocity_limit is None else self.velocity_limit, float)
        q_idx, v_idx, base_v = [], [], []
        for joint in model.joints[1:]:
            if joint.nq == 1 and joint.nv == 1:
                q_idx.append(joint.idx_q)
                v_idx.append(joint.idx_v)
            else:
                base_v.extend(range(joint.idx_v, joint.idx_v + joint.nv))
        self.q_idx, self.v_idx = np.array(q_idx, int), np.array(v_idx, int)
        self.base_v = np.array(base_v, int)
        self.vmax = np.minimum(vmax, 1e6)
        self.vmax[self.base_v] = self.base_velocity_limit

    def bounds(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        lb, ub = -self.vmax.copy(), self.vmax.copy()
        q_now = q[self.q_idx]
        to_lower = (self.lower[self.q_idx] - q_now) / dt
        to_upper = (self.upper[self.q_idx] - q_now) / dt
        lb[self.v_idx] = np.maximum(lb[self.v_idx], np.minimum(to_lower, 0.0))
        ub[self.v_idx] = np.minimum(ub[self.v_idx], np.maximum(to_upper, 0.0))
        return lb, ub

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Remove the QP's tolerance-sized overshoot of a position limit (<= 1e-6 rad)."""
        q = q.copy()
        q[self.q_idx] = np.clip(q[self.q_idx], self.lower[self.q_idx], self.upper[self.q_idx])
        return q

    def violation(self, q: np.ndarray) -> float:
        qa = q[self.q_idx]
        return float(max(0.0, np.max(self.lower[self.q_idx] - qa), np.max(qa - self.upper[self.q_idx])))


@dataclass
class DamperSettings:
    influence_distance: float = 0.05   # delta_i, m: rows only for pairs closer than this
    safety_distance: float = 0.01      # delta_s, m
    gain: float = 0.5                  # epsilon, -


@dataclass
class Damper:
    """Velocity-damper rows for the pairs of one CollisionModel.

    contact_pairs: (shape, obstacle) pairs allowed to touch: a contact link's
    touching shape against the surface it is placed on.  They get the
    non-penetration row instead of the obstacle damper.
    """

    collision: CollisionModel
    self_settings: DamperSettings = field(default_factory=DamperSettings)
    obstacle_settings: DamperSettings = field(default_factory=DamperSettings)
    contact_pairs: tuple = ()
    allowed_penetration: float = 0.005     # m, for contact_pairs
    contact_gain: float = 0.5              # epsilon of the non-penetration rows (-)
    check_self: bool = True

    def __post_init__(self):
        contact = {tuple(p) for p in self.contact_pairs}
        collision = self.collision
        self.contact_pairs = tuple(p for p in collision.obstacle_pairs if p in contact)
        self.avoid_pairs = [p for p in collision.obstacle_pairs if p not in contact]
        self.touch_settings = DamperSettings(influence_distance=np.inf,
                                             safety_distance=-self.allowed_penetration, gain=self.contact_gain)
        groups = [("self", list(collision.self_pairs) if self.check_self else [], self.self_settings),
                  ("obstacle", self.avoid_pairs, self.obstacle_settings),
                  ("contact", list(self.contact_pairs), self.touch_settings)]
        # one plan for every pair, with each pair's damper parameters beside it
        self._plan = collision.plan([p for _, pairs, _ in groups for p in pairs])
        self._group_of = {p: name for name, pairs, _ in groups for p in pairs}
        self._settings = {p: settings for _, pairs, settings in groups for p in pairs}
        per_pair = [self._settings[p] for p in self._plan.names]
        self._influence = np.array([s.influence_distance for s in per_pair])
        self._safety = np.array([s.safety_distance for s in per_pair])
        self._gain = np.array([s.gain for s in per_pair])

    def measure(self, kin: Kinematics, cull: bool = True) -> Distances:
        """Distances of every pair; with `cull`, FCL pairs beyond their influence distance are skipped."""
        self.collision.place(kin)
        return self._plan.evaluate(self._influence if cull else np.inf)

    def pair_minimum(self, kin: Kinematics) -> np.ndarray:
        """Every pair's smallest distance (over its rows), in the order of the pair list; inf without rows."""
        every = self.measure(kin, cull=False)
        nearest = np.full(len(self._plan.names), np.inf)
        np.minimum.at(nearest, every.index, every.distance)
        return nearest

    def guaranteed(self, before: np.ndarray) -> np.ndarray:
        """Per pair, the distance a step that obeys the rows keeps to first order: its distance before the
        step, or its safety distance when farther than that (the rows let it approach down to it)."""
        return np.minimum(before, self._safety)

    def groups(self, kin: Kinematics) -> dict[str, Distances]:
        """Every pair's distance (no culling), split into self / obstacle / contact pairs."""
        every = self.measure(kin, cull=False)
        labels = np.array([self._group_of[p] for p in every.pairs])
        return {name: every.subset(labels == name) for name in ("self", "obstacle", "contact")}

    def rows(self, kin: Kinematics, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """G v <= h for the pairs inside their influence distance (and every touching pair)."""
        every = self.measure(kin)
        near = (every.distance < self._influence[every.index]) & every.normal.any(axis=1)
        if not near.any():
            return np.zeros((0, kin.model.nv)), np.zeros(0)
        active = every.subset(near)
        G = -self.collision.distance_jacobians(kin, active)
        return G, self._gain[active.index] * (active.distance - self._safety[active.index]) / dt
