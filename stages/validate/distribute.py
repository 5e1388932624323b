"""Internal-force distribution: servo offsets that move load between the contacts into their friction cones.

Under position servos, which of several contacts carries how much, and with
how much friction, is set by the servos' stiffness and millimetre-sized
geometric differences, not by the plan: on the sample climbs the forearms sat
at the friction limit (|f_t| = mu f_n) for tens of seconds and slid, while a
knee or a sole next to them had friction to spare.  A humanoid with joint
torque sensing (COMAN has it) redistributes such internal forces; this module
is that loop.

Every 1 / press_rate_hz, from the measured contact force f_c of every active
contact c (its normal force on its planned surface along that surface's
normal plus its friction, a sole's taken at its contact frame), one small QP
finds the nearest distribution with the same net force and moment (so nothing
pushes the body) with every contact inside a friction pyramid shrunk to
``distribute_friction_ratio`` x mu and pushing with at least
``distribute_min_force_n``:

    minimise   sum_c |f*_c - f_c|^2
    subject to sum_c f*_c = sum_c f_c,   sum_c (p_c - p_0) x f*_c = sum_c (p_c - p_0) x f_c,
               |f*_c . t_i| <= ratio mu / sqrt(2) (f*_c . n_c),   f*_c . n_c >= min force.

The difference is an internal force.  With the contacts where they are, the
servo targets that realise it are the joint torques -J_c' (f*_c - f_c) over
the servo stiffness (the static balance tau = g - J_c' f at an unchanged
posture), so the offsets integrate them at ``distribute_gain_per_s``:

    o <- clip(o - gain dt sum_c J_c' (f*_c - f_c) / kp, +-distribute_max_offset_rad).

Around the changes of the contact set:

- a contact the plan is about to release (active, but not in the stage the
  transition leads to) is unloaded first: the QP is asked for at most
  ``distribute_release_force_n`` on it, in cones of
  ``distribute_release_friction_ratio`` x mu (where that has no solution, the
  plain QP above);
- for ``distribute_release_hold_s`` after a release the offsets fade at the
  loop's gain (the body settles onto the contacts it kept);
- for ``distribute_touchdown_hold_s`` after a hand or an elbow touches down the
  offsets are held: its forearm rocks onto its second end, a transient the
  QP's point forces do not describe.  A knee's touchdown is not held: that is
  where the load has to move.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from schemas import LINKS
from schemas.transitions import SURFACES
from stages.ik.qp import INFINITY, make_backend


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def nearest_distribution(measured: np.ndarray, points: np.ndarray, normals: np.ndarray, mu: float,
                         min_force: np.ndarray | float, qp, max_normal: np.ndarray | None = None
                         ) -> np.ndarray | None:
    """The contact forces (k, 3) nearest ``measured`` (k, 3) with the same net force and moment about
    ``points[0]``, each inside its friction pyramid (half-width ``mu`` per tangent), pushing with at least
    ``min_force`` (per contact, or one for all) along its normal, and with at most ``max_normal`` (per
    contact, inf for none) when given; None when there is none."""
    k = len(measured)
    minimum = np.broadcast_to(np.asarray(min_force, float), (k,))
    equality = np.zeros((6, 3 * k))
    for i, point in enumerate(points):
        equality[:3, 3 * i:3 * i + 3] = np.eye(3)
        equality[3:, 3 * i:3 * i + 3] = pin.skew(point - points[0])
    rows, bounds = [], []

    def add(i, row, bound):
        full = np.zeros(3 * k)
        full[3 * i:3 * i + 3] = row
        rows.append(full)
        bounds.append(bound)

    for i, normal in enumerate(normals):
        t1, t2 = tangent_basis(normal)
        for tangent in (t1, -t1, t2, -t2):
            add(i, tangent - mu * normal, 0.0)
        add(i, -normal, -minimum[i])
        if max_normal is not None and np.isfinite(max_normal[i]):
            add(i, normal, max_normal[i])
    flat = measured.ravel()
    free = np.full(3 * k, INFINITY)
    result = qp.solve(np.eye(3 * k), -flat, -free, free, np.array(rows), np.array(bounds), equality,
                      equality @ flat)
    return result.x.reshape(k, 3) if result.ok else None


class InternalForces:
    """The distribution loop's state (joint offsets, plan.joint_names order) and its update."""

    def __init__(self, robot, plan, shape_names: list[str], params: dict, servo_kp: np.ndarray,
                 friction: float):
        self.robot, self.plan = robot, plan
        self.data = robot.model.createData()
        self.columns = [robot.model.joints[robot.model.getJointId(name)].idx_v for name in plan.joint_names]
        self.gain = float(params["distribute_gain_per_s"])
        pyramid = float(friction) / np.sqrt(2.0)  # the pyramid inscribed in the cone
        self.mu = float(params["distribute_friction_ratio"]) * pyramid
        self.release_mu = float(params["distribute_release_friction_ratio"]) * pyramid
        self.release_force = float(params["distribute_release_force_n"])
        self.min_force = float(params["distribute_min_force_n"])
        self.max_offset = float(params["distribute_max_offset_rad"])
        self.release_hold = float(params["distribute_release_hold_s"])
        self.touchdown_hold = float(params["distribute_touchdown_hold_s"])
        self.kp = np.asarray(servo_kp, float)
        self.shape_of = {link: shape_names.index(c.shape) for link, c in robot.contact_links.items()}
        self.offset = np.zeros(len(self.columns))
        self.qp = make_backend("daqp")
        self.previous: set[str] | None = None
        self.fading_until = self.holding_until = -np.inf

    def update(self, active: dict, t: float, shape_force: np.ndarray, friction: np.ndarray,
               dt: float) -> np.ndarray:
        """The offsets (J,) after one update at instant t; ``active``: link -> its planned contact
        (Plan.active_contacts_at), ``shape_force`` (S, F) and ``friction`` (S, 3) measured."""
        links = sorted(active, key=lambda link: (not self.robot.is_sole(link), LINKS.index(link)))  # soles first
        self._note_changes(set(links), t)
        if t < self.holding_until:
            return self.offset
        if t < self.fading_until or len(links) < 2:
            self.offset *= max(0.0, 1.0 - self.gain * dt)
            return self.offset
        model, data = self.robot.model, self.data
        q = self.plan.q_at(self.robot, t)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        frames = [self.robot.contact_links[link].frame_id for link in links]
        normals = np.array([np.asarray(active[link].normal, float) for link in links])
        measured = np.array([shape_force[self.shape_of[link], SURFACES.index(active[link].surface)] * normal
                             + friction[self.shape_of[link]] for link, normal in zip(links, normals)])
        positions = np.array([data.oMf[frame].translation for frame in frames])
        wanted = self._distribution(measured, positions, normals, self._leaving(links, t))
        if wanted is None:  # no distribution inside the shrunk cones: keep the offsets
            return self.offset
        torque = np.zeros(len(self.columns))
        for frame, change in zip(frames, wanted - measured):
            jacobian = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3, self.columns]
            torque -= jacobian.T @ change
        self.offset = np.clip(self.offset + self.gain * dt * torque / self.kp, -self.max_offset, self.max_offset)
        return self.offset

    def _note_changes(self, links: set[str], t: float) -> None:
        if self.previous is not None:
            if self.previous - links:
                self.fading_until = t + self.release_hold
            if any(not link.endswith("Knee") and not self.robot.is_sole(link) for link in links - self.previous):
                self.holding_until = t + self.touchdown_hold
        self.previous = links

    def _leaving(self, links: list[str], t: float) -> np.ndarray:
        """Per contact: whether the plan releases it in the transition under way."""
        stage = int(self.plan.contact_stage_at(np.array([t]))[0])
        kept = {c.link for c in self.plan.contacts_of(stage)}
        return np.array([link not in kept for link in links])

    def _distribution(self, measured, positions, normals, leaving) -> np.ndarray | None:
        minimum = np.where(leaving, 0.0, self.min_force)
        if leaving.any():
            unloaded = nearest_distribution(measured, positions, normals, self.release_mu, minimum, self.qp,
                                            np.where(leaving, self.release_force, np.inf))
            if unloaded is not None:
                return unloaded
        return nearest_distribution(measured, positions, normals, self.mu, minimum, self.qp)
