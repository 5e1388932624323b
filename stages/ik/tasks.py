"""Kinematic tasks: each gives an error e(q) and its Jacobian J = de/dv.

The solver asks every task for the velocity that removes a fraction `gain` of
its error in one step of length dt:

    J v = -gain * e / dt

and, inside a priority level, minimises  sum_i weight_i * |J_i v + gain_i e_i / dt|^2.
`weight` is a scalar or one number per error row (e.g. to weight the position
and the orientation rows of a frame differently).

Errors and Jacobians (v is the tangent velocity, J_f the frame Jacobian):

- FrameTask      e = log6(T*^-1 T)           (6, local frame)   J = Jlog6(E) J_f,local
- PointTask      e = p - p*                  (3, world)         J = J_p,world
- RelativeFrameTask  T_rel = T_ref^-1 T,  e = log6(T_rel*^-1 T_rel)
                 J = Jlog6(E) (J_f,local - Ad(T_rel^-1) J_ref,local)
- RelativePointTask  p_rel = R_ref^T (p - o_ref),  e = p_rel - p_rel*   (reference axes)
                 J = R_ref^T (J_p - J_{ref body at p})
- NormalAlignmentTask  e = R a - n*  (a: frame axis, n*: target direction; world)
                 J = -[R a]x J_w  (rank 2: rotation about n* does not change it)
- HeadingTask    e = n.(d* x u)  (1 row: the heading of a frame axis a about a world normal n; h = R a less its
                 n part, u = h/|h|, d* the target heading; rolling and pitching about the axis leave it unchanged)
                 J = (a x g)' J_w / |h|,  g = (I - u u') (n x d*)
- ComTask        e = c - c*                  J = J_com
- PostureTask    e = q (-) q_hint on the actuated joints, J = I (selection of their velocities)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from stages.ik.kinematics import LOCAL, Kinematics, skew


@dataclass
class Task:
    """Base: subclasses implement `error_and_jacobian`."""

    name: str
    gain: float = 0.5
    weight: float | np.ndarray = 1.0

    def error_and_jacobian(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def error(self, kin: Kinematics) -> np.ndarray:
        return self.error_and_jacobian(kin)[0]

    def row_weights(self, rows: int) -> np.ndarray:
        weight = np.broadcast_to(np.asarray(self.weight, dtype=float), (rows,))
        return weight


def _frame_id(model: pin.Model, frame: str | int) -> int:
    if isinstance(frame, (int, np.integer)):
        return int(frame)
    if not model.existFrame(frame):
        raise KeyError(f"frame {frame!r} not in the model")
    return model.getFrameId(frame)


@dataclass
class FrameTask(Task):
    """6D pose of a frame in the world."""

    frame_id: int = 0
    target: pin.SE3 = field(default_factory=pin.SE3.Identity)

    def error_and_jacobian(self, kin):
        pose_error = self.target.actInv(kin.frame_pose(self.frame_id))
        error = pin.log6(pose_error).vector
        jac = pin.Jlog6(pose_error) @ kin.frame_jacobian(self.frame_id, LOCAL)
        return error, jac


@dataclass
class PointTask(Task):
    """3D position of a point fixed to a frame (offset in the frame), world axes."""

    frame_id: int = 0
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def point(self, kin) -> np.ndarray:
        return kin.frame_pose(self.frame_id).act(np.asarray(self.offset, dtype=float))

    def error_and_jacobian(self, kin):
        point = self.point(kin)
        joint = kin.model.frames[self.frame_id].parentJoint
        return point - self.target, kin.point_jacobian(joint, point)


@dataclass
class RelativeFrameTask(Task):
    """6D pose of a frame relative to a reference frame: Jacobian in the reference's terms."""

    frame_id: int = 0
    reference_id: int = 0
    target: pin.SE3 = field(default_factory=pin.SE3.Identity)  # pose in the reference frame

    def error_and_jacobian(self, kin):
        relative = kin.frame_pose(self.reference_id).actInv(kin.frame_pose(self.frame_id))
        pose_error = self.target.actInv(relative)
        relative_twist_jac = (kin.frame_jacobian(self.frame_id, LOCAL)
                              - relative.toActionMatrixInverse() @ kin.frame_jacobian(self.reference_id, LOCAL))
        return pin.log6(pose_error).vector, pin.Jlog6(pose_error) @ relative_twist_jac


@dataclass
class RelativePointTask(Task):
    """3D point of a frame expressed in a reference frame's axes and origin."""

    frame_id: int = 0
    reference_id: int = 0
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))  # in the reference frame
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def error_and_jacobian(self, kin):
        model = kin.model
        point = kin.frame_pose(self.frame_id).act(np.asarray(self.offset, dtype=float))
        reference = kin.frame_pose(self.reference_id)
        relative = reference.actInv(point)
        jac_point = kin.point_jacobian(model.frames[self.frame_id].parentJoint, point)
        jac_carried = kin.point_jacobian(model.frames[self.reference_id].parentJoint, point)
        return relative - self.target, reference.rotation.T @ (jac_point - jac_carried)


@dataclass
class NormalAlignmentTask(Task):
    """Align a frame axis (local coordinates) with a world direction, e.g. a sole's z with a surface normal."""

    frame_id: int = 0
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    target_direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def error_and_jacobian(self, kin):
        rotation = kin.frame_pose(self.frame_id).rotation
        axis_world = rotation @ (np.asarray(self.axis, float) / np.linalg.norm(self.axis))
        target = np.asarray(self.target_direction, float) / np.linalg.norm(self.target_direction)
        angular = kin.frame_jacobian(self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:]
        return axis_world - target, -skew(axis_world) @ angular


def heading(axis_world: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The unit direction of ``axis_world`` in the plane normal to ``normal`` (zero when along the normal)."""
    h = axis_world - (axis_world @ normal) * normal
    length = np.linalg.norm(h)
    return h / length if length > 1e-9 else np.zeros(3)


@dataclass
class HeadingTask(Task):
    """The heading of a frame axis about a world normal (1 row: the sine of its turn from the target heading)."""

    frame_id: int = 0
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))      # frame coordinates
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))    # world
    target_heading: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))  # world, normal to it

    def error_and_jacobian(self, kin):
        pose = kin.frame_pose(self.frame_id)
        normal = np.asarray(self.normal, float)
        target = heading(np.asarray(self.target_heading, float), normal)
        axis_world = pose.rotation @ np.asarray(self.axis, float)
        projected = axis_world - (axis_world @ normal) * normal
        length = max(float(np.linalg.norm(projected)), 1e-9)
        unit = projected / length
        turn = float(normal @ np.cross(target, unit))
        across = np.cross(normal, target)
        across = across - unit * (unit @ across)  # d(h/|h|)/dt is normal to h/|h|
        angular = kin.frame_jacobian(self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:]
        return np.array([turn]), (np.cross(axis_world, across) @ angular / length)[None, :]


@dataclass
class ComTask(Task):
    """Centre of mass position (world)."""

    target: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def error_and_jacobian(self, kin):
        return kin.com() - self.target, kin.com_jacobian()


@dataclass
class PostureTask(Task):
    """Actuated joints towards a hint: T = (I, K (q_hint - q)).

    Only joints with one configuration and one velocity coordinate (revolute,
    prismatic) are driven; the free-flyer is left to the other tasks.
    """

    q_hint: np.ndarray | None = None
    _selection: np.ndarray | None = field(default=None, repr=False)
    _jacobian: np.ndarray | None = field(default=None, repr=False)

    def selection(self, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
        if self._selection is None:
            q_idx, v_idx = [], []
            for joint in model.joints[1:]:
                if joint.nq == 1 and joint.nv == 1:
                    q_idx.append(joint.idx_q)
                    v_idx.append(joint.idx_v)
            self._selection = (np.array(q_idx), np.array(v_idx))
        return self._selection

    def error_and_jacobian(self, kin):
        q_idx, v_idx = self.selection(kin.model)
        if self._jacobian is None:
            self._jacobian = np.zeros((len(v_idx), kin.model.nv))
            self._jacobian[np.arange(len(v_idx)), v_idx] = 1.0
        return kin.q[q_idx] - self.q_hint[q_idx], self._jacobian


def frame_id(model: pin.Model, frame: str | int) -> int:
    """Frame index from a name (KeyError naming the frame when missing)."""
    return _frame_id(model, frame)
