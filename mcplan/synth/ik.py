"""Whole-body inverse kinematics for the synthetic demonstrator (one QP per iteration, daqp).

Hard equalities: the points (and, for feet, orientations) of the links in
contact.  Soft tasks (weighted least squares): moving links along their
paths, segment orientations, the posture reference.  Inequalities: joint
range of motion, no collision sphere below the floor or inside the table,
and contact points of links not in contact kept a clearance away from every
surface (so that contact is unambiguous in the ground truth).
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np
import pinocchio as pin

from mcplan.synth.geometry import TableScene
from mcplan.synth.skeleton import Skeleton


@dataclass
class PointTask:
    segment: str
    local: np.ndarray          # point in the segment frame
    target: np.ndarray         # world (obstacle frame) target
    weight: float = 0.0        # 0 = hard equality


@dataclass
class RotationTask:
    segment: str
    target: np.ndarray         # 3x3 world rotation
    weight: float = 0.0        # 0 = hard equality
    free_axis: np.ndarray | None = None   # world axis about which rotation is left free


def _cross(a, b):
    """Row-wise cross product of (N,3) arrays (np.cross is slow for small arrays)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


class BodyIK:
    def __init__(self, sk: Skeleton, scene: TableScene, params: dict):
        self.sk = sk
        self.scene = scene
        self.model = sk.model
        self.data = sk.model.createData()
        self.p = params
        self.sphere_seg = [sp.segment for sp in sk.spheres]
        self.sphere_local = np.array([sp.center for sp in sk.spheres])
        self.sphere_radius = np.array([sp.radius for sp in sk.spheres])
        self.segment_order = list(sk.frame_id)
        seg_index = {s: i for i, s in enumerate(self.segment_order)}
        self.sphere_seg_index = np.array([seg_index[s] for s in self.sphere_seg])
        self._jac = {}

    # -- kinematics helpers -------------------------------------------------
    def _update(self, q):
        pin.forwardKinematics(self.model, self.data, q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self._jac = {}

    def placement(self, segment) -> pin.SE3:
        return self.data.oMf[self.sk.frame_id[segment]]

    def _frame_jacobian(self, segment):
        if segment not in self._jac:
            self._jac[segment] = pin.getFrameJacobian(
                self.model, self.data, self.sk.frame_id[segment], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return self._jac[segment]

    def point_world(self, segment, local):
        M = self.placement(segment)
        return M.rotation @ local + M.translation

    def point_jacobian(self, segment, local):
        M = self.placement(segment)
        J = self._frame_jacobian(segment)
        r = M.rotation @ local
        return J[:3] - _skew(r) @ J[3:]

    def sphere_centers(self):
        R = np.array([self.placement(s).rotation for s in self.segment_order])
        T = np.array([self.placement(s).translation for s in self.segment_order])
        idx = self.sphere_seg_index
        return np.einsum("nij,nj->ni", R[idx], self.sphere_local) + T[idx]

    # -- the solver ---------------------------------------------------------
    def solve(self, q, points=(), rotations=(), q_ref=None, posture_weights=None,
              clear=(), iterations=None, max_change=None):
        """Iterate QP steps from q; returns (q, worst hard-task error in m or rad).

        ``max_change`` (nv,) bounds how far the result may move from the start
        (a velocity limit times the time step), so the motion cannot jump.
        """
        p = self.p
        q_start = q.copy()
        iterations = iterations or p["ik_iterations"]
        nv = self.model.nv
        err = np.inf
        trust, v_prev = 1.0, None
        for _ in range(iterations):
            self._update(q)
            H = np.eye(nv) * p["ik_damping"]
            f = np.zeros(nv)
            err = 0.0

            def add(task, J, e):
                nonlocal H, f, err
                if not task.weight:   # a contact: weighted far above everything else
                    err = max(err, float(np.linalg.norm(e)))
                    e = self._limited(e)
                w = task.weight or p["ik_contact_weight"]
                H += w * J.T @ J
                f -= w * J.T @ e

            for task in points:
                add(task, self.point_jacobian(task.segment, task.local),
                    task.target - self.point_world(task.segment, task.local))
            for task in rotations:
                M = self.placement(task.segment)
                e = pin.log3(task.target @ M.rotation.T)      # world-frame rotation error
                J = self._frame_jacobian(task.segment)[3:]
                if task.free_axis is not None:
                    P = np.eye(3) - np.outer(task.free_axis, task.free_axis)
                    e, J = P @ e, P @ J
                add(task, J, e)
            if q_ref is not None:
                e = pin.difference(self.model, q, q_ref)
                H += np.diag(posture_weights)
                f -= posture_weights * e
            A_in, lo_in = self._inequalities(q, clear)
            bounds = None
            if max_change is not None:
                moved = pin.difference(self.model, q_start, q)
                bounds = (-max_change - moved, max_change - moved)
            v = self._qp(q, H, f, A_in, lo_in, bounds)
            # a step that undoes the last one means the linearisation is too coarse: shrink
            if v_prev is not None and v @ v_prev < -0.5 * np.linalg.norm(v) * np.linalg.norm(v_prev):
                trust *= 0.5
            else:
                trust = min(1.0, trust * 1.5)
            v_prev = v
            v = trust * v
            q = pin.integrate(self.model, q, v)
            if err < p["ik_tolerance_m"] and np.linalg.norm(v) < p["ik_step_tolerance"]:
                break
        self._update(q)
        return q, err

    def _limited(self, e):
        """A hard task's error, shortened so that one step stays within the linearisation."""
        n = float(np.linalg.norm(e))
        limit = self.p["ik_max_task_step"]
        return e if n <= limit else e * (limit / n)

    def _inequalities(self, q, clear):
        """Rows A v >= lo: spheres out of floor and table, clearance of free contact points."""
        p = self.p
        rows, lows = [], []
        centers = self.sphere_centers()
        dist, normal = self.scene.distance(centers)
        dist = dist - self.sphere_radius
        active = np.flatnonzero(dist < p["ik_activation_m"])
        for seg_i in np.unique(self.sphere_seg_index[active]):
            mine = active[self.sphere_seg_index[active] == seg_i]
            segment = self.segment_order[seg_i]
            J = self._frame_jacobian(segment)
            r = centers[mine] - self.placement(segment).translation
            n = normal[mine]
            # n . (v_origin + w x r) = n . v_origin + (r x n) . w
            rows.extend(n @ J[:3] + _cross(r, n) @ J[3:])
            lows.extend(-dist[mine])
        for segment, local in clear:
            x = self.point_world(segment, local)
            d, n = self.scene.distance(x[None])
            if d[0] < p["clearance_m"] + p["ik_activation_m"]:
                rows.append(n[0] @ self.point_jacobian(segment, local))
                lows.append(p["clearance_m"] - d[0])
        return rows, lows

    def _qp(self, q, H, f, A_in, lo_in, bounds=None):
        nv = self.model.nv
        step = self.p["ik_max_step"]
        lo_b = np.full(nv, -step)
        hi_b = np.full(nv, step)
        lo_b[6:] = np.maximum(lo_b[6:], self.model.lowerPositionLimit[7:] - q[7:])
        hi_b[6:] = np.minimum(hi_b[6:], self.model.upperPositionLimit[7:] - q[7:])
        if bounds is not None:
            lo_b = np.maximum(lo_b, np.minimum(bounds[0], 0.0))
            hi_b = np.minimum(hi_b, np.maximum(bounds[1], 0.0))
        hi_b = np.maximum(hi_b, lo_b)   # a joint pushed past its limit may only come back
        if not A_in:
            x, _, flag, _ = daqp.solve(H, f, np.zeros((0, nv)), hi_b, lo_b)
            return np.asarray(x)
        A = np.vstack(A_in)
        upper = np.concatenate([hi_b, np.full(len(A_in), 1e9)])
        lower = np.concatenate([lo_b, np.array(lo_in, float)])
        x, _, flag, _ = daqp.solve(H, f, A, upper, lower)
        if flag < 1:   # cannot clear everything in one step: clear what it can
            sense = np.zeros(len(upper), dtype=np.int32)
            sense[nv:] = 8
            x, _, flag, _ = daqp.solve(H, f, A, upper, lower, sense)
        if flag < 1:
            x = np.clip(np.linalg.solve(H, -f), lo_b, hi_b)
        return np.asarray(x)
