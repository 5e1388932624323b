"""Internal-force distribution: servo offsets that move load between the point contacts into their cones.

Under position servos, which of several contacts carries how much, and with
how much friction, is set by the servos' stiffness and millimetre-sized
geometric differences, not by the plan: on the sample climb's kneeling stages
the forearms sit at the friction limit (|f_t| = mu f_n) for tens of seconds and
slide, while a knee next to them has ample friction to spare.  A humanoid with
joint torque sensing redistributes such internal forces; this module is that
loop, for the stages whose contacts are all points (hands, elbows, knees: no
sole active).

Every 1 / press_rate_hz, from the measured contact force f_c of every active
point contact c (normal force on its planned surface along that surface's
normal, plus its friction), one small QP finds the nearest distribution that
keeps the same net force and moment (so nothing pushes the body) with every
contact inside a friction pyramid shrunk to ``distribute_friction_ratio`` x mu
and pushing with at least ``distribute_min_force_n``:

    minimise   sum_c |f*_c - f_c|^2
    subject to sum_c f*_c = sum_c f_c,   sum_c (p_c - p_0) x f*_c = sum_c (p_c - p_0) x f_c,
               |f*_c . t_i| <= ratio mu / sqrt(2) (f*_c . n_c),   f*_c . n_c >= min force.

The difference is an internal force.  With the contacts where they are, the
servo targets that realise it are the joint torques -J_c' (f*_c - f_c) over
the servo stiffness (the static balance tau = g - J_c' f at an unchanged
posture), so the offsets integrate them at ``distribute_gain_per_s``:

    o <- clip(o - gain dt sum_c J_c' (f*_c - f_c) / kp, +-distribute_max_offset_rad).

With a sole active (standing, or a knee beside a foot) the offsets fade at the
same rate instead: there the redistribution among the point contacts moved the
knee and forearms 3-7 cm on the sample climbs (see README).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from schemas.transitions import SURFACES
from stages.ik.qp import INFINITY, make_backend


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def nearest_distribution(measured: np.ndarray, points: np.ndarray, normals: np.ndarray, mu: float,
                         min_force: float, qp) -> np.ndarray | None:
    """The contact forces (k, 3) nearest ``measured`` (k, 3) with the same net force and moment about
    ``points[0]``, each inside its friction pyramid (half-width ``mu`` per tangent) and pushing with at least
    ``min_force`` along its normal; None when there is none."""
    k = len(measured)
    equality = np.zeros((6, 3 * k))
    for i, point in enumerate(points):
        equality[:3, 3 * i:3 * i + 3] = np.eye(3)
        equality[3:, 3 * i:3 * i + 3] = pin.skew(point - points[0])
    rows, bounds = [], []
    for i, normal in enumerate(normals):
        t1, t2 = tangent_basis(normal)
        for row, bound in ((t1 - mu * normal, 0.0), (-t1 - mu * normal, 0.0), (t2 - mu * normal, 0.0),
                           (-t2 - mu * normal, 0.0), (-normal, -min_force)):
            full = np.zeros(3 * k)
            full[3 * i:3 * i + 3] = row
            rows.append(full)
            bounds.append(bound)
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
        self.mu = float(params["distribute_friction_ratio"]) * float(friction) / np.sqrt(2.0)
        self.min_force = float(params["distribute_min_force_n"])
        self.max_offset = float(params["distribute_max_offset_rad"])
        self.kp = np.asarray(servo_kp, float)
        self.is_sole = {link: robot.shape(c.shape).kind == "box" for link, c in robot.contact_links.items()}
        self.shape_of = {link: shape_names.index(c.shape) for link, c in robot.contact_links.items()}
        self.offset = np.zeros(len(self.columns))
        self.qp = make_backend("daqp")

    def update(self, active: dict, t: float, shape_force: np.ndarray, friction: np.ndarray,
               dt: float) -> np.ndarray:
        """The offsets (J,) after one update at instant t; ``active``: link -> its planned contact (press.py's
        ContactPress.planned), ``shape_force`` (S, F) and ``friction`` (S, 3) measured."""
        points = [link for link in active if not self.is_sole[link]]
        if len(points) < 2 or any(self.is_sole[link] for link in active):
            self.offset *= max(0.0, 1.0 - self.gain * dt)
            return self.offset
        model, data = self.robot.model, self.data
        q = self.plan.q_at(self.robot, t)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        frames = [self.robot.contact_links[link].frame_id for link in points]
        normals = np.array([np.asarray(active[link].normal, float) for link in points])
        measured = np.array([shape_force[self.shape_of[link], SURFACES.index(active[link].surface)] * normal
                             + friction[self.shape_of[link]] for link, normal in zip(points, normals)])
        positions = np.array([data.oMf[frame].translation for frame in frames])
        wanted = nearest_distribution(measured, positions, normals, self.mu, self.min_force, self.qp)
        if wanted is None:  # no distribution inside the shrunk cones: keep the offsets
            return self.offset
        torque = np.zeros(len(self.columns))
        for frame, change in zip(frames, wanted - measured):
            jacobian = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3, self.columns]
            torque -= jacobian.T @ change
        self.offset = np.clip(self.offset + self.gain * dt * torque / self.kp, -self.max_offset, self.max_offset)
        return self.offset
