"""Hierarchical differential IK: a cascade of QPs over priority levels, iterated to convergence.

One iteration at configuration q:

1. every task gives (e_i, J_i); level k stacks its tasks' rows
       A_k = sqrt(w) J,   b_k = -sqrt(w) gain e / dt
2. level k solves
       min_v |A_k v - b_k|^2 + damping |v|^2
       s.t.  lb <= v <= ub                  (every BoxLimit: joint position and velocity limits)
             G v <= h                       (every other Limit's rows: velocity dampers, ...)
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
3. the caller steps q <- pin.integrate(model, q, v dt) (and clips the QP
   tolerance's overshoot of a position limit: ConfigurationLimit.clip).

The loop is the caller's: it updates a `Kinematics` at q, calls `step`, integrates
the step and decides when to stop.  `step` keeps no state: whether the first level
was met exactly (the shortcut above) is returned in the StepResult and passed to the
next call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from stages.ik.kinematics import Kinematics
from stages.ik.limits import BoxLimit, Limit
from stages.ik.qp import make_backend
from stages.ik.tasks import Task


@dataclass
class StepResult:
    v: np.ndarray
    level_residuals: list[float]      # |A_k v - b_k| per level, weighted rows
    failed_level: int | None          # first level whose QP failed, None when all solved
    status: str
    first_level_exact: bool = False   # the first level was met exactly: pass it to the next step


def _independent_rows(A: np.ndarray, b: np.ndarray, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """An equivalent set of linearly independent equality rows (consistent system)."""
    U, S, Vt = np.linalg.svd(A, full_matrices=False)
    keep = S > rtol * max(S[0] if len(S) else 0.0, 1.0)
    return Vt[keep], (U[:, keep].T @ b) / S[keep]


# OpenBLAS runs a product of more multiply-adds than this on several threads; on shared cores those threads cost
# milliseconds per product, so a large Gram matrix is summed from row blocks below it
GRAM_BLOCK = 262144


def gram(A: np.ndarray) -> np.ndarray:
    """A' A, in row blocks of at most GRAM_BLOCK multiply-adds each (one block at robot sizes)."""
    rows = max(1, GRAM_BLOCK // max(A.shape[1] ** 2, 1))
    if len(A) <= rows:
        return A.T @ A
    return sum(A[k:k + rows].T @ A[k:k + rows] for k in range(0, len(A), rows))


def level_rows(kin: Kinematics, tasks: Sequence[Task], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A level's least-squares rows (A, b): sqrt(w) J and -sqrt(w) gain e / dt of every task, stacked."""
    jacs, rhs = [], []
    for task in tasks:
        error, jac = task.error_and_jacobian(kin)
        root_w = np.sqrt(task.row_weights(len(error)))
        jacs.append(root_w[:, None] * jac)
        rhs.append(-root_w * task.gain * error / dt)
    return np.vstack(jacs), np.concatenate(rhs)


def limit_constraints(kin: Kinematics, limits: Sequence[Limit], dt: float):
    """(lb, ub, G, h): the boxes of the BoxLimits intersected, the rows of the others stacked (None: none)."""
    nv = kin.model.nv
    lb, ub = np.full(nv, -np.inf), np.full(nv, np.inf)
    G, h = [], []
    for limit in limits:
        if isinstance(limit, BoxLimit):
            lower, upper = limit.velocity_bounds(kin, dt)
            lb, ub = np.maximum(lb, lower), np.minimum(ub, upper)
        else:
            constraint = limit.compute_qp_inequalities(kin, dt)
            if not constraint.inactive:
                G.append(constraint.G)
                h.append(constraint.h)
    if not G:
        return lb, ub, None, None
    return lb, ub, np.vstack(G), np.concatenate(h)


def step(kin: Kinematics, levels: Sequence[Sequence[Task]], limits: Sequence[Limit], dt: float,
         damping: float = 1e-6, solver="daqp", first_level_exact: bool = False) -> StepResult:
    """One velocity of the cascade at the configuration `kin` was updated to (see the module docstring).

    levels: task lists, highest priority first (empty levels are skipped); limits: applied in every level;
    solver: a QP backend (stages.ik.qp) or its name; first_level_exact: the previous step's
    `StepResult.first_level_exact` (False for a first step).
    """
    qp = make_backend(solver) if isinstance(solver, str) else solver
    lb, ub, G, h = limit_constraints(kin, limits, dt)
    nv = kin.model.nv
    eye = np.eye(nv)

    def solve_level(A, b, eq_A, eq_b):
        H, f = gram(A) + damping * eye, -A.T @ b
        result = qp.solve(H, f, lb, ub, G, h, eq_A, eq_b)
        if not result.ok and eq_A is not None and len(eq_A):  # retry with an independent set of equalities
            result = qp.solve(H, f, lb, ub, G, h, *_independent_rows(eq_A, eq_b))
        return result

    rows = [level_rows(kin, level, dt) if level else None for level in levels]
    order = [k for k, r in enumerate(rows) if r is not None]
    v = np.zeros(nv)
    eq_A, eq_b = np.zeros((0, nv)), np.zeros(0)
    failed, status = None, "ok"
    i = 0
    if len(order) > 1 and first_level_exact:
        # Shortcut: when the first level was met exactly at the last step (supports usually are), hold it
        # as A_1 v = b_1 inside level 2's QP instead of solving it first; its optimum is then A_1 v = b_1
        # (up to the damping), so the cascade is the same with one QP fewer.
        (A1, b1), (A2, b2) = rows[order[0]], rows[order[1]]
        result = solve_level(A2, b2, A1, b1)
        if result.ok:
            v = result.x
            eq_A, eq_b = np.vstack([A1, A2]), np.concatenate([b1, A2 @ v])
            i = 2
        else:
            first_level_exact = False
    while i < len(order):
        k = order[i]
        A, b = rows[k]
        result = solve_level(A, b, eq_A, eq_b)
        if not result.ok:
            failed, status = k, f"level {k + 1}: {result.status}; kept level {k}"
            break
        v = result.x
        if i == 0:
            first_level_exact = bool(np.linalg.norm(A @ v - b) <= 1e-6 * (1.0 + np.linalg.norm(b)))
        eq_A, eq_b = np.vstack([eq_A, A]), np.concatenate([eq_b, A @ v])
        i += 1
    residuals = [0.0 if r is None else float(np.linalg.norm(r[0] @ v - r[1])) for r in rows]
    return StepResult(v, residuals, failed, status, first_level_exact)


def task_errors(kin: Kinematics, levels: Sequence[Sequence[Task]]) -> dict[str, float]:
    """|e| of every task at the configuration `kin` was updated to, by task name."""
    return {task.name: float(np.linalg.norm(task.error(kin))) for level in levels for task in level}
