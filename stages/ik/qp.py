"""Quadratic programs of IK size behind one interface.

    minimise   1/2 x' H x + f' x
    subject to lb <= x <= ub,  G x <= h,  A x = b

`ClarabelQP` calls Clarabel directly (the reference interior-point solver);
`DaqpQP` calls DAQP (a dual active-set solver, about ten times faster at this
size).  Both return a `QPResult`; tests check that they agree to 1e-6.
`FallbackQP` composes backends: the next one is asked when one reports failure.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import daqp
import numpy as np
from scipy import sparse

INFINITY = 1e20  # bounds beyond this are treated as absent


@dataclass
class QPResult:
    x: np.ndarray | None
    ok: bool
    status: str


class DaqpQP:
    """DAQP; with `soft_rows`, the G rows are soft (DAQP relaxes those it cannot meet, at a cost)."""

    name = "daqp"

    def __init__(self, primal_tol: float = 1e-9, iter_limit: int = 2000, soft_rows: bool = False):
        self.primal_tol = primal_tol
        self.iter_limit = iter_limit
        self.soft_rows = soft_rows

    def solve(self, H, f, lb, ub, G=None, h=None, A=None, b=None) -> QPResult:
        n = H.shape[0]
        has_g, has_a = G is not None and len(G) > 0, A is not None and len(A) > 0
        m_g, m_a = (len(G) if has_g else 0), (len(A) if has_a else 0)
        # the first n bounds are simple bounds on x; then G rows (upper only); then equalities
        upper = np.empty(n + m_g + m_a)
        lower = np.empty(n + m_g + m_a)
        upper[:n], lower[:n] = np.minimum(ub, INFINITY), np.maximum(lb, -INFINITY)
        sense = np.zeros(n + m_g + m_a, np.int32)
        rows = np.empty((m_g + m_a, n))
        if has_g:
            rows[:m_g] = G
            upper[n:n + m_g], lower[n:n + m_g] = h, -INFINITY
            if self.soft_rows:
                sense[n:n + m_g] = 8  # soft
        if has_a:
            rows[m_g:] = A
            upper[n + m_g:], lower[n + m_g:] = b, b
            sense[n + m_g:] = 5  # equality
        x, _, exitflag, _ = daqp.solve(np.ascontiguousarray(H, float), np.ascontiguousarray(f, float), rows,
                                       upper, lower, sense, primal_tol=self.primal_tol, iter_limit=self.iter_limit)
        ok = exitflag in (1, 2)  # 1 optimal, 2 soft-optimal
        return QPResult(np.asarray(x) if ok else None, ok, f"daqp exitflag {exitflag}")


class ClarabelQP:
    name = "clarabel"

    def __init__(self, tol: float = 1e-10, max_iter: int = 200):
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
        settings.max_iter = max_iter
        self.settings = settings

    def solve(self, H, f, lb, ub, G=None, h=None, A=None, b=None) -> QPResult:
        n = H.shape[0]
        eye = np.eye(n)
        finite_up, finite_low = ub < INFINITY, lb > -INFINITY
        blocks, rhs, cones = [], [], []
        if A is not None and len(A):
            blocks.append(A)
            rhs.append(b)
            cones.append(clarabel.ZeroConeT(len(b)))
        ineq_rows = [eye[finite_up], -eye[finite_low]]
        ineq_rhs = [ub[finite_up], -lb[finite_low]]
        if G is not None and len(G):
            ineq_rows.append(G)
            ineq_rhs.append(h)
        ineq = np.vstack(ineq_rows)
        if len(ineq):
            blocks.append(ineq)
            rhs.append(np.concatenate(ineq_rhs))
            cones.append(clarabel.NonnegativeConeT(len(ineq)))
        P = sparse.triu(sparse.csc_matrix(H), format="csc")
        Acon = sparse.csc_matrix(np.vstack(blocks)) if blocks else sparse.csc_matrix((0, n))
        bcon = np.concatenate(rhs) if rhs else np.zeros(0)
        solution = clarabel.DefaultSolver(P, np.asarray(f, float), Acon, bcon, cones, self.settings).solve()
        status = str(solution.status)
        ok = status in ("Solved", "AlmostSolved")
        return QPResult(np.array(solution.x) if ok else None, ok, f"clarabel {status}")


class FallbackQP:
    """Backends tried in order until one solves.

    With many supports the stacked equalities of the levels above are linearly
    dependent (two points on one forearm) and dampers sit exactly at their
    safety distance; DAQP then occasionally reports infeasibility where the
    interior-point solver finds the solution.
    """

    def __init__(self, backends):
        self.backends = list(backends)
        self.name = "+".join(b.name for b in self.backends)

    def solve(self, H, f, lb, ub, G=None, h=None, A=None, b=None) -> QPResult:
        for backend in self.backends:
            result = backend.solve(H, f, lb, ub, G, h, A, b)
            if result.ok:
                break
        return result


BACKENDS = {"daqp": DaqpQP, "clarabel": ClarabelQP}


def make_backend(name: str, fallback: str | None = None):
    """The backend `name`; with `fallback` (another name), that one is asked when `name` fails."""
    for n in (name, fallback):
        if n is not None and n not in BACKENDS:
            raise ValueError(f"unknown QP backend {n!r} (daqp or clarabel)")
    if fallback is None or fallback == name:
        return BACKENDS[name]()
    return FallbackQP([BACKENDS[name](), BACKENDS[fallback]()])
