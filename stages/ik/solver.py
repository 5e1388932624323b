"""Hierarchical differential IK: a cascade of QPs over priority levels, iterated to convergence.

One iteration at configuration q:

1. every task gives (e_i, J_i); level k stacks its tasks' rows
       A_k = sqrt(w) J,   b_k = -sqrt(w) gain e / dt
2. level k solves
       min_v |A_k v - b_k|^2 + damping |v|^2
       s.t.  lb <= v <= ub                  (joint position and velocity limits)
             G v <= h                       (velocity dampers)
             A_j v = A_j v_j*   for j < k   (keep the optimum of every level above)
   Soft priorities are the weights inside a level; hard priorities are the
   equalities.  Tasks of different levels may share directions, so the
   stacked equalities can be linearly dependent (but always consistent);
   both backends accept that, and a failed solve is retried once with an
   independent set of rows (SVD).  The damping (default 1e-6, in the units of
   the squared task rows, 1/s^2) keeps H positive definite when a level does
   not constrain every direction; it slows convergence near singularities but
   does not move the fixed point (v = 0 at zero error).
   If a level's QP fails (numerically infeasible), the optimum of the level
   above is kept and the step reports it.  When the first level was met
   exactly at the previous step, it is held as an equality inside the second
   level's QP (one QP fewer; the same solution up to the damping) and solved
   on its own again as soon as that QP fails.
3. q <- pin.integrate(model, q, v dt)   (position-limit overshoot of the QP
   tolerance is clipped).

Stopping rules (`solve`): stop when the largest joint step |v dt|_inf falls below
`step_tolerance` (a fixed point: the levels cannot improve further under the
constraints), or after `max_iterations`.  Convergence of the targets themselves
is judged by the caller from the reported task errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stages.ik.kinematics import Kinematics
from stages.ik.limits import Damper, JointBounds
from stages.ik.qp import make_backend
from stages.ik.tasks import Task


@dataclass
class StepResult:
    v: np.ndarray
    level_residuals: list[float]      # |A_k v - b_k| per level, weighted rows
    failed_level: int | None          # first level whose QP failed, None when all solved
    status: str


@dataclass
class IKResult:
    q: np.ndarray
    iterations: int
    converged: bool
    status: str
    task_errors: dict[str, float]          # |e| of each task at the final configuration
    level_errors: list[float]              # max task error per level
    level_residuals: list[float]           # QP residual per level at the last step
    min_self_distance: float
    min_obstacle_distance: float
    limit_violation: float                 # rad, largest position-limit excess (0 when within)


def _independent_rows(A: np.ndarray, b: np.ndarray, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """An equivalent set of linearly independent equality rows (consistent system)."""
    U, S, Vt = np.linalg.svd(A, full_matrices=False)
    keep = S > rtol * max(S[0] if len(S) else 0.0, 1.0)
    return Vt[keep], (U[:, keep].T @ b) / S[keep]


class HierarchicalIK:
    """A stack of priority levels (lists of tasks) under joint bounds and velocity dampers."""

    def __init__(self, model: pin.Model, levels: list[list[Task]], bounds: JointBounds,
                 damper: Damper | None = None, dt: float = 0.05, damping: float = 1e-6,
                 backend: str = "daqp", data: pin.Data | None = None):
        self.model = model
        self.levels = [list(level) for level in levels]
        self.bounds = bounds
        self.damper = damper
        self.dt = dt
        self.damping = damping
        self.backend = make_backend(backend) if isinstance(backend, str) else backend
        self.kin = Kinematics(model, data)
        self._first_level_exact = False  # see `step`

    # -- one iteration -------------------------------------------------------------
    def level_rows(self, level: list[Task]) -> tuple[np.ndarray, np.ndarray]:
        jacs, rhs = [], []
        for task in level:
            error, jac = task.error_and_jacobian(self.kin)
            root_w = np.sqrt(task.row_weights(len(error)))
            jacs.append(root_w[:, None] * jac)
            rhs.append(-root_w * task.gain * error / self.dt)
        return np.vstack(jacs), np.concatenate(rhs)

    def constraints(self, q: np.ndarray):
        lb, ub = self.bounds.bounds(q, self.dt)
        if self.damper is None:
            return lb, ub, None, None
        G, h = self.damper.rows(self.kin, self.dt)
        return lb, ub, G, h

    def _solve_level(self, A, b, lb, ub, G, h, eq_A, eq_b):
        H, f = A.T @ A + self.damping * np.eye(self.model.nv), -A.T @ b
        result = self.backend.solve(H, f, lb, ub, G, h, eq_A, eq_b)
        if not result.ok and eq_A is not None and len(eq_A):  # retry with an independent set of equalities
            result = self.backend.solve(H, f, lb, ub, G, h, *_independent_rows(eq_A, eq_b))
        return result

    def step(self, q: np.ndarray) -> StepResult:
        self.kin.update(q)
        lb, ub, G, h = self.constraints(q)
        nv = self.model.nv
        rows = [self.level_rows(level) if level else None for level in self.levels]
        order = [k for k, r in enumerate(rows) if r is not None]
        v = np.zeros(nv)
        eq_A, eq_b = np.zeros((0, nv)), np.zeros(0)
        failed, status = None, "ok"
        i = 0
        if len(order) > 1 and self._first_level_exact:
            # Shortcut: when the first level was met exactly at the last step (supports usually are),
            # hold it as A_1 v = b_1 inside level 2's QP instead of solving it first; its optimum is then
            # A_1 v = b_1 (up to the damping), so the cascade is the same with one QP fewer.
            (A1, b1), (A2, b2) = rows[order[0]], rows[order[1]]
            result = self._solve_level(A2, b2, lb, ub, G, h, A1, b1)
            if result.ok:
                v = result.x
                eq_A, eq_b = np.vstack([A1, A2]), np.concatenate([b1, A2 @ v])
                i = 2
            else:
                self._first_level_exact = False
        while i < len(order) and failed is None:
            k = order[i]
            A, b = rows[k]
            result = self._solve_level(A, b, lb, ub, G, h, eq_A, eq_b)
            if not result.ok:
                failed, status = k, f"level {k + 1}: {result.status}; kept level {k}"
                break
            v = result.x
            if i == 0:
                self._first_level_exact = bool(np.linalg.norm(A @ v - b) <= 1e-6 * (1.0 + np.linalg.norm(b)))
            eq_A, eq_b = np.vstack([eq_A, A]), np.concatenate([eq_b, A @ v])
            i += 1
        residuals = [0.0 if r is None else float(np.linalg.norm(r[0] @ v - r[1])) for r in rows]
        return StepResult(v, residuals, failed, status)

    # -- iterate -----------------------------------------------------------------------
    def solve(self, q0: np.ndarray, max_iterations: int = 200, step_tolerance: float = 1e-5) -> IKResult:
        q = np.array(q0, float)
        step = None
        converged, iterations = False, 0
        for iterations in range(1, max_iterations + 1):
            step = self.step(q)
            if step.failed_level == 0:
                break
            q = self.bounds.clip(pin.integrate(self.model, q, step.v * self.dt))
            if np.max(np.abs(step.v)) * self.dt < step_tolerance:
                converged = True
                break
        status = "converged" if converged else ("failed" if step and step.failed_level == 0 else "max_iterations")
        if step is not None and step.failed_level is not None:
            status += f" ({step.status})"
        return self.report(q, iterations, converged, status, step)

    def report(self, q, iterations, converged, status, step) -> IKResult:
        self.kin.update(q)
        task_errors, level_errors = {}, []
        for level in self.levels:
            errors = [float(np.linalg.norm(task.error(self.kin))) for task in level]
            task_errors.update({task.name: e for task, e in zip(level, errors)})
            level_errors.append(max(errors, default=0.0))
        min_self, min_obstacle = np.inf, np.inf
        if self.damper is not None:
            groups = self.damper.groups(self.kin)
            min_self, min_obstacle = groups["self"].minimum(), groups["obstacle"].minimum()
        return IKResult(q, iterations, converged, status, task_errors, level_errors,
                        step.level_residuals if step else [], float(min_self), float(min_obstacle),
                        self.bounds.violation(q))
