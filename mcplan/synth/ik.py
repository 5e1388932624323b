"""Whole-body inverse kinematics for the synthetic demonstrator, on the IK core of stages/ik.

One priority level (one weighted QP per iteration) with a step of length 1, so
a velocity is the displacement of one iteration.  Tasks: the points (and, for
feet, orientations) of the links in contact, weighted far above everything else
(`ik_contact_weight`, their correction per iteration capped at
`ik_max_task_step`); moving links along their paths, segment orientations and
the posture reference, with their own weights.  Limits: every coordinate moves
at most `ik_max_step` per iteration, the joints' range of motion, an optional
bound on the travel from the start configuration, no collision sphere below
the floor or inside the table, and the contact points of links not in contact
kept a clearance away from every surface (so that contact is unambiguous in
the ground truth).  When the rows cannot all be met in one step, they are
relaxed (soft), and as a last resort ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mcplan.synth.geometry import TableScene
from mcplan.synth.skeleton import Skeleton
from stages.ik import (BoxLimit, ConfigurationLimit, Constraint, DaqpQP, FallbackQP, Kinematics, Limit,
                       QPResult, Task, VelocityLimit, step)
from stages.ik import PointTask as FramePointTask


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


def _capped(error: np.ndarray, limit: float | None) -> np.ndarray:
    """An error shortened to `limit` (None: as it is), so that one step stays within the linearisation."""
    n = float(np.linalg.norm(error))
    return error if limit is None or n <= limit else error * (limit / n)


@dataclass
class HeldPoint(FramePointTask):
    """A segment point to its world target, its correction per step capped at `max_error` (None: not)."""

    max_error: float | None = None

    def error_and_jacobian(self, kin):
        error, jac = super().error_and_jacobian(kin)
        return _capped(error, self.max_error), jac

    def full_error(self, kin) -> float:
        return float(np.linalg.norm(super().error_and_jacobian(kin)[0]))


@dataclass
class Orientation(Task):
    """A segment's world rotation R towards R*: e = log3(R R*^T) (world axes), J = the angular Jacobian;
    with `free_axis`, the rotation about that world axis is left free (both projected off it)."""

    frame_id: int = 0
    target: np.ndarray | None = None
    free_axis: np.ndarray | None = None
    max_error: float | None = None

    def _raw(self, kin):
        error = -pin.log3(self.target @ kin.frame_pose(self.frame_id).rotation.T)
        jac = kin.frame_jacobian(self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:]
        if self.free_axis is not None:
            projection = np.eye(3) - np.outer(self.free_axis, self.free_axis)
            error, jac = projection @ error, projection @ jac
        return error, jac

    def error_and_jacobian(self, kin):
        error, jac = self._raw(kin)
        return _capped(error, self.max_error), jac

    def full_error(self, kin) -> float:
        return float(np.linalg.norm(self._raw(kin)[0]))


@dataclass
class Posture(Task):
    """Every coordinate (the pelvis too) towards a reference: e = q (-) q_ref, J = I, one weight each."""

    q_ref: np.ndarray | None = None

    def error_and_jacobian(self, kin):
        return -pin.difference(kin.model, kin.q, self.q_ref), np.eye(kin.model.nv)


class TravelLimit(BoxLimit):
    """No coordinate moves more than max_change (nv) from q_start in total: the motion cannot jump."""

    def __init__(self, model: pin.Model, q_start: np.ndarray, max_change: np.ndarray):
        self.model, self.q_start, self.max_change = model, q_start.copy(), np.asarray(max_change, float)

    def velocity_bounds(self, kin, dt):
        moved = pin.difference(self.model, self.q_start, kin.q)
        return np.minimum(-self.max_change - moved, 0.0) / dt, np.maximum(self.max_change - moved, 0.0) / dt


class SceneClearance(Limit):
    """Points of the body kept `clearance` (each its own, m: a sphere's radius for its centre) away from the
    floor and the table: for the points closer than clearance + activation, d' >= -(d - clearance) / dt
    along the surface's normal."""

    def __init__(self, scene: TableScene, model: pin.Model, frames, local_points, clearance, activation: float):
        self.scene, self.frames = scene, np.asarray(frames, int)
        self.joints = np.array([model.frames[int(f)].parentJoint for f in self.frames], int)
        self.local_points = np.asarray(local_points, float).reshape(-1, 3)
        self.clearance, self.activation = np.asarray(clearance, float), activation

    def points(self, kin: Kinematics) -> np.ndarray:
        poses = [kin.frame_pose(int(f)) for f in self.frames]
        return np.array([M.rotation @ p + M.translation for M, p in zip(poses, self.local_points)]).reshape(-1, 3)

    def compute_qp_inequalities(self, kin, dt):
        points = self.points(kin)
        distance, normal = self.scene.distance(points)
        near = np.flatnonzero(distance < self.clearance + self.activation)
        if not len(near):
            return Constraint()
        rows = kin.point_jacobian_rows(self.joints[near], points[near], normal[near])
        return Constraint(-rows, (distance[near] - self.clearance[near]) / dt)


class BoxedLeastSquares:
    """The last resort: the unconstrained optimum clipped to the box (rows and equalities ignored)."""

    name = "boxed least squares"

    def solve(self, H, f, lb, ub, G=None, h=None, A=None, b=None) -> QPResult:
        return QPResult(np.clip(np.linalg.solve(H, -f), lb, ub), True, self.name)


class BodyIK:
    def __init__(self, sk: Skeleton, scene: TableScene, params: dict):
        self.sk = sk
        self.scene = scene
        self.model = sk.model
        self.kin = Kinematics(sk.model)
        self.p = params
        self.joints = ConfigurationLimit(sk.model)
        nv = sk.model.nv
        self.step_limit = VelocityLimit(sk.model, np.full(nv, params["ik_max_step"]),
                                        base_velocity_limit=params["ik_max_step"])
        self.spheres = SceneClearance(scene, sk.model, [sk.frame_id[sp.segment] for sp in sk.spheres],
                                      [sp.center for sp in sk.spheres], [sp.radius for sp in sk.spheres],
                                      params["ik_activation_m"])
        self.solver = FallbackQP([DaqpQP(), DaqpQP(soft_rows=True), BoxedLeastSquares()])

    # -- kinematics helpers -------------------------------------------------
    def update(self, q):
        self.kin.update(q)

    def placement(self, segment) -> pin.SE3:
        return self.kin.frame_pose(self.sk.frame_id[segment])

    def point_world(self, segment, local):
        M = self.placement(segment)
        return M.rotation @ local + M.translation

    # -- the problem --------------------------------------------------------
    def tasks(self, points, rotations, q_ref, posture_weights) -> tuple[list[Task], list[Task]]:
        """(every task, the hard ones): hard tasks get the contact weight and a capped correction."""
        p = self.p
        hard = p["ik_max_task_step"]
        tasks, held = [], []
        for task in points:
            frame = self.sk.frame_id[task.segment]
            held_point = HeldPoint(task.segment, 1.0, task.weight or p["ik_contact_weight"], frame_id=frame,
                                   target=np.asarray(task.target, float), offset=np.asarray(task.local, float),
                                   max_error=None if task.weight else hard)
            tasks.append(held_point)
            if not task.weight:
                held.append(held_point)
        for task in rotations:
            orientation = Orientation(task.segment, 1.0, task.weight or p["ik_contact_weight"],
                                      frame_id=self.sk.frame_id[task.segment], target=task.target,
                                      free_axis=task.free_axis, max_error=None if task.weight else hard)
            tasks.append(orientation)
            if not task.weight:
                held.append(orientation)
        if q_ref is not None:
            tasks.append(Posture("posture", 1.0, np.asarray(posture_weights, float), q_ref=q_ref))
        return tasks, held

    def clearance(self, clear) -> SceneClearance:
        """The contact points of links not in contact, `clearance_m` from every surface."""
        return SceneClearance(self.scene, self.model, [self.sk.frame_id[segment] for segment, _ in clear],
                              [local for _, local in clear], np.full(len(clear), self.p["clearance_m"]),
                              self.p["ik_activation_m"])

    # -- the solver ---------------------------------------------------------
    def solve(self, q, points=(), rotations=(), q_ref=None, posture_weights=None,
              clear=(), iterations=None, max_change=None):
        """Iterate QP steps from q; returns (q, worst hard-task error in m or rad).

        ``max_change`` (nv,) bounds how far the result may move from the start
        (a velocity limit times the time step), so the motion cannot jump.
        """
        p = self.p
        tasks, held = self.tasks(points, rotations, q_ref, posture_weights)
        limits = [self.step_limit, self.joints, self.spheres]
        if clear:
            limits.append(self.clearance(clear))
        if max_change is not None:
            limits.append(TravelLimit(self.model, q, max_change))
        err = np.inf
        trust, v_prev = 1.0, None
        for _ in range(iterations or p["ik_iterations"]):
            self.kin.update(q)
            err = max((task.full_error(self.kin) for task in held), default=0.0)
            v = step(self.kin, [tasks], limits, 1.0, p["ik_damping"], self.solver).v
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
        self.kin.update(q)
        return q, err
