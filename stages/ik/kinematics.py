"""One kinematic evaluation of a configuration, shared by every task and constraint.

All tasks of one IK iteration read the same `Kinematics`: forward kinematics,
every joint Jacobian and every frame placement are computed once by `update`,
and the Jacobians of frames and of arbitrary points are then cheap slices.
Velocities live in Pinocchio's tangent space (nv), so a configuration is moved
with ``pin.integrate(model, q, v * dt)``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL


def skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of N x 3 arrays (np.cross costs ten times more at this size)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


class Kinematics:
    """Pinocchio data for one configuration, with Jacobian helpers."""

    def __init__(self, model: pin.Model, data: pin.Data | None = None):
        self.model = model
        self.data = data if data is not None else model.createData()
        self.q = pin.neutral(model)
        self._com_jacobian = None
        self.spatial_jacobian = np.zeros((6, model.nv))
        # velocity coordinates that move each joint's body (its ancestors' and its own)
        self.support_mask = np.zeros((model.njoints, model.nv))
        for joint_id in range(1, model.njoints):
            for ancestor in model.supports[joint_id]:
                if ancestor > 0:
                    j = model.joints[ancestor]
                    self.support_mask[joint_id, j.idx_v:j.idx_v + j.nv] = 1.0

    def update(self, q: np.ndarray) -> "Kinematics":
        self.q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, self.q)  # also runs forward kinematics
        pin.updateFramePlacements(self.model, self.data)
        self.spatial_jacobian = self.data.J  # world frame, spatial velocity at the world origin
        self._com_jacobian = None
        return self

    # -- placements -----------------------------------------------------------------
    def frame_pose(self, frame_id: int) -> pin.SE3:
        return self.data.oMf[frame_id]

    def joint_pose(self, joint_id: int) -> pin.SE3:
        return self.data.oMi[joint_id]

    # -- Jacobians --------------------------------------------------------------------
    def frame_jacobian(self, frame_id: int, reference=LOCAL) -> np.ndarray:
        """6 x nv, linear rows first (Pinocchio's Motion order)."""
        return pin.getFrameJacobian(self.model, self.data, frame_id, reference)

    def joint_jacobian_world(self, joint_id: int) -> np.ndarray:
        """6 x nv of the joint origin, world-aligned axes."""
        return pin.getJointJacobian(self.model, self.data, joint_id, LWA)

    def point_jacobian(self, joint_id: int, point_world: np.ndarray) -> np.ndarray:
        """3 x nv velocity Jacobian of a point fixed to `joint_id`'s body, world axes."""
        jac = self.spatial_jacobian
        # spatial velocity (v0, w) at the world origin: v_p = v0 + w x p = v0 - [p]x w
        return self.support_mask[joint_id] * (jac[:3] - skew(np.asarray(point_world, float)) @ jac[3:])

    def point_jacobian_rows(self, joint_ids: np.ndarray, points: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """N x nv rows n_k . J_{p_k}: the velocity of points p_k (on joints' bodies) along directions n_k.

        n . (v0 + w x p) = n . v0 + (p x n) . w, with (v0, w) from the world spatial Jacobian.
        """
        jac = self.spatial_jacobian
        rows = directions @ jac[:3] + cross_rows(points, directions) @ jac[3:]
        return rows * self.support_mask[joint_ids]

    def com(self) -> np.ndarray:
        self.com_jacobian()
        return self.data.com[0].copy()

    def com_jacobian(self) -> np.ndarray:
        """3 x nv Jacobian of the centre of mass (computed once per update)."""
        if self._com_jacobian is None:
            self._com_jacobian = pin.jacobianCenterOfMass(self.model, self.data, self.q, False).copy()
        return self._com_jacobian
