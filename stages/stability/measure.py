"""Static contact stability and torque feasibility of a posture, as one linear program.

Model.  Every contact is a point force f_i at a world point p_i, inside the
friction pyramid inscribed in the Coulomb cone around the contact normal n_i
(pointing from the surface into the robot):

    f_i = sum_j lambda_ij (n_i + mu t_ij),   lambda_ij >= 0,

with `cone_edges` tangent directions t_ij evenly spaced (4: the pyramid
whose edges lie on the cone, so every force it allows is physically
possible).  A foot is four such points at the corners of its sole.

Quantities (W = m g the weight, c0 the centre of mass, u_k the `directions`
horizontal unit vectors at angles 2 pi k / N):

- equilibrium: sum f = W e_z and sum (p_i - c0) x f_i = 0 (gravity alone).
- torque ratio t*: the smallest max_j |tau_j| / tau_max_j over all
  equilibrium forces, with tau = g(q) - sum J_i^T f_i on the actuated joints
  (Pinocchio's generalised gravity and contact Jacobians).  t* > 1: every
  equilibrium needs a joint beyond its effort limit (rejected).
- disturbance margin (N): for each u_k the largest s_k such that a force s_k u_k
  applied at the CoM is still balanced (sum f = W e_z - s_k u_k, moments about
  the CoM unchanged); the margin is min_k s_k, the push the posture resists in
  its weakest direction.  For a point mass over four floor contacts and a push
  along a pyramid edge direction this is mu W when friction binds, or
  W a / h when tipping binds (a the CoM's horizontal distance to the support
  edge, h its height).  It does not include the torque limits (those are
  judged at the nominal equilibrium by t*).
- CoM margin (m): for each u_k the largest shift c_k of the CoM along u_k
  for which gravity is still balanced: the distance along u_k to the edge of
  the static-equilibrium support region (the support polygon for coplanar
  horizontal contacts); the margin is min_k c_k.

All three are decoupled blocks of one LP (minimise t - sum s_k / W - sum c_k,
each block has its own forces).  backend "clarabel" solves that LP in one
Clarabel call (the reference); backend "daqp" (default, about ten times
faster) solves the nominal block as a small LP and each margin block through
its 7-variable dual, with DAQP.  Tests check that both agree.  If the
nominal block is infeasible there is no equilibrium at all.  The disturbance and CoM margins
are capped (`margin_cap_n`, `com_margin_cap_m`) so the LP stays bounded when a
direction is unlimited (e.g. contacts on opposite walls).
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import daqp
import numpy as np
import pinocchio as pin
from scipy import sparse

from stages.ik.kinematics import Kinematics, cross_rows

GRAVITY = 9.81


@dataclass
class ContactPoint:
    """A unilateral point contact on the robot."""

    name: str
    joint_id: int            # the Pinocchio joint whose body carries the point
    position: np.ndarray     # world, m
    normal: np.ndarray       # unit, from the surface into the robot


@dataclass
class StabilityResult:
    status: str                    # "stable", "no_equilibrium", "torque_limit", "solver_error"
    feasible: bool                 # stable: in equilibrium and within the effort limits
    margin_n: float                # weakest-direction disturbance force resisted (N); 0 when not in equilibrium
    com_margin_m: float            # weakest-direction CoM distance to the equilibrium region's edge (m); nan if none
    torque_ratio: float            # min over equilibrium forces of max |tau| / limit; inf when no equilibrium
    margins_n: np.ndarray          # per direction (N)
    com_margins_m: np.ndarray      # per direction (m)
    forces: np.ndarray             # contact forces of the torque-optimal equilibrium, one row per contact (N)
    torques: np.ndarray            # the matching actuated joint torques (Nm)


def point_contacts_on_frame(model: pin.Model, data: pin.Data, frame_id: int, local_points,
                            normal_world, name: str) -> list[ContactPoint]:
    """Contact points given in a frame (e.g. the four sole corners), with one world normal."""
    frame = model.frames[frame_id]
    pose = data.oMf[frame_id]
    normal = np.asarray(normal_world, float) / np.linalg.norm(normal_world)
    return [ContactPoint(f"{name}:{k}", frame.parentJoint, pose.act(np.asarray(p, float)), normal)
            for k, p in enumerate(local_points)]


def rectangle_corners(length: float, width: float, centre=(0.0, 0.0)) -> list[np.ndarray]:
    """Corners of a length (x) by width (y) rectangle in its frame's z = 0 plane."""
    cx, cy = centre
    return [np.array([cx + sx * length / 2, cy + sy * width / 2, 0.0]) for sx in (1, -1) for sy in (1, -1)]


def _tangents(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent pairs (n x 3 each); for a vertical normal t1 = x, t2 = y (pyramid edges
    along the axes)."""
    helper = np.where((np.abs(normals[:, 1]) < 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    t1 = cross_rows(helper, normals)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, cross_rows(normals, t1)


class StabilityEvaluator:
    """Evaluates postures of one robot model (reuses its Pinocchio data)."""

    def __init__(self, model: pin.Model, params: dict, friction: float,
                 effort_limit: np.ndarray | None = None):
        self.model = model
        self.data = model.createData()
        self.friction = float(friction)
        self.edges = int(params["cone_edges"])
        self.directions = int(params["directions"])
        self.margin_cap = float(params["margin_cap_n"])
        self.com_cap = float(params["com_margin_cap_m"])
        angles = 2 * np.pi * np.arange(self.directions) / self.directions
        self.units = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        # moment of the weight about the CoM when the CoM shifts by c u_k:  -W (u_k x e_z) per unit c
        self.shift_moments = np.stack([np.sin(angles), -np.cos(angles), np.zeros_like(angles)], axis=1)
        self.weight = pin.computeTotalMass(model) * GRAVITY
        # the scalar's column in each margin block's balance rows, and its cap
        zeros = np.zeros((self.directions, 3))
        self.block_columns = np.vstack([np.hstack([self.units, zeros]),
                                        np.hstack([zeros, -self.weight * self.shift_moments])])
        self.block_caps = np.concatenate([np.full(self.directions, self.margin_cap),
                                          np.full(self.directions, self.com_cap)])
        self.actuated_v = np.array([j.idx_v for j in model.joints[1:] if j.nv == 1 and j.nq == 1], int)
        limits = np.asarray(model.effortLimit if effort_limit is None else effort_limit, float)
        self.effort = limits[self.actuated_v] if len(limits) == model.nv else limits
        self.support_mask = Kinematics(model).support_mask
        self._generator_cache: dict[bytes, np.ndarray] = {}
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        tol = float(params.get("solver_tolerance", 1e-8))
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
        self.settings = settings
        self.backend = params.get("backend", "daqp")
        self.com_margin = bool(params.get("com_margin", True))  # False: skip the CoM blocks (daqp only)
        if self.backend not in ("daqp", "clarabel"):
            raise ValueError(f"unknown stability backend {self.backend!r} (daqp or clarabel)")

    # -- pieces of the LP --------------------------------------------------------------------
    def generators(self, contacts: list[ContactPoint]) -> np.ndarray:
        """3 x (n E): the pyramid edge vectors, contact by contact (cached by the set of normals)."""
        normals = np.array([c.normal for c in contacts], float)
        key = normals.tobytes()
        if key not in self._generator_cache:
            if len(self._generator_cache) > 64:
                self._generator_cache.clear()
            self._generator_cache[key] = self._edge_vectors(normals)
        return self._generator_cache[key]

    def _edge_vectors(self, normals: np.ndarray) -> np.ndarray:
        normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        t1, t2 = _tangents(normals)
        angles = 2 * np.pi * np.arange(self.edges) / self.edges
        tangential = (np.cos(angles)[None, :, None] * t1[:, None, :]
                      + np.sin(angles)[None, :, None] * t2[:, None, :])          # n x E x 3
        return (normals[:, None, :] + self.friction * tangential).reshape(-1, 3).T

    def evaluate(self, q: np.ndarray, contacts: list[ContactPoint]) -> StabilityResult:
        model, data = self.model, self.data
        if not contacts:
            return self._no_equilibrium(0)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        com = pin.centerOfMass(model, data, q, False)
        pin.computeJointJacobians(model, data, q)
        gens = self.generators(contacts)                           # 3 x m
        m = gens.shape[1]
        points = np.repeat(np.array([c.position for c in contacts]), self.edges, axis=0)
        moments = cross_rows(points - com, gens.T).T               # 3 x m, about the CoM
        # torque map: tau = g_a - T lambda
        # edge j of contact i acts on the generalised coordinates through g_ij . J_{p_i}
        # = g . v0 + (p x g) . w  with (v0, w) from the world spatial Jacobian, masked to the body's chain
        joints = np.repeat([c.joint_id for c in contacts], self.edges)
        spatial = data.J
        rows = (gens.T @ spatial[:3] + cross_rows(points, gens.T) @ spatial[3:]) * self.support_mask[joints]
        T = rows[:, self.actuated_v].T
        solve = self._solve_daqp if self.backend == "daqp" else self._solve
        solution = solve(gens, moments, T, gravity[self.actuated_v])
        if solution is None:
            return self._no_equilibrium(len(contacts))
        return self._result(solution, gens, T, gravity[self.actuated_v], len(contacts))

    # -- the LP --------------------------------------------------------------------------------
    # Variables: 2N + 1 blocks of (m edge coefficients, one scalar): block 0 the nominal
    # equilibrium and t, blocks 1..N a push along u_k and s_k, blocks N+1..2N a CoM shift along
    # u_k and c_k.

    def _solve(self, gens, moments, T, gravity_a):
        m, N, W = gens.shape[1], self.directions, self.weight
        blocks, width = 2 * N + 1, m + 1
        n_var = blocks * width
        balance = np.vstack([gens, moments])                                   # 6 x m
        # equalities: balance @ lambda_b (+ scalar column) = [W e_z, 0]
        r, c = np.nonzero(np.ones((6, m)))
        eq_rows = [(6 * np.arange(blocks)[:, None] + r).ravel()]
        eq_cols = [(width * np.arange(blocks)[:, None] + c).ravel()]
        eq_vals = [np.tile(balance[r, c], blocks)]
        ez = np.array([0.0, 0.0, 1.0])
        push = np.arange(1, N + 1)
        shift = np.arange(N + 1, 2 * N + 1)
        eq_rows += [(6 * push[:, None] + np.arange(3)).ravel(), (6 * shift[:, None] + 3 + np.arange(3)).ravel()]
        eq_cols += [np.repeat(width * push + m, 3), np.repeat(width * shift + m, 3)]
        eq_vals += [self.units.ravel(), (-W * self.shift_moments).ravel()]
        n_eq = 6 * blocks
        # inequalities: |g_a - T lambda_0| <= t tau_max;  -lambda <= 0, -t <= 0;  s_k, c_k <= caps
        n_a = len(gravity_a)
        tr, tc = np.nonzero(np.ones((n_a, m)))
        lam_cols = (width * np.arange(blocks)[:, None] + np.arange(m)).ravel()
        sign_cols = np.concatenate([lam_cols, [m]])
        scalar_cols = width * np.arange(1, blocks) + m
        row0 = n_eq
        in_rows = [row0 + tr, row0 + n_a + tr, row0 + np.arange(2 * n_a),
                   row0 + 2 * n_a + np.arange(len(sign_cols)),
                   row0 + 2 * n_a + len(sign_cols) + np.arange(len(scalar_cols))]
        in_cols = [tc, tc, np.full(2 * n_a, m), sign_cols, scalar_cols]
        in_vals = [-T[tr, tc], T[tr, tc], -np.concatenate([self.effort, self.effort]),
                   -np.ones(len(sign_cols)), np.ones(len(scalar_cols))]
        n_in = 2 * n_a + len(sign_cols) + len(scalar_cols)
        A = sparse.csc_matrix((np.concatenate(eq_vals + in_vals),
                               (np.concatenate(eq_rows + in_rows), np.concatenate(eq_cols + in_cols))),
                              shape=(n_eq + n_in, n_var))
        b = np.concatenate([np.tile(np.concatenate([W * ez, np.zeros(3)]), blocks),
                            -gravity_a, gravity_a, np.zeros(len(sign_cols)),
                            np.full(N, self.margin_cap), np.full(N, self.com_cap)])
        # row scaling for the interior point: balance rows in units of the weight, torque rows in
        # units of each joint's limit
        scale = np.concatenate([np.full(n_eq, 1.0 / W), 1.0 / np.concatenate([self.effort, self.effort]),
                                np.ones(n_in - 2 * n_a)])
        A = (sparse.diags(scale) @ A).tocsc()
        b = scale * b
        cost = np.zeros(n_var)
        cost[m] = 1.0
        cost[width * push + m] = -1.0 / W
        cost[width * shift + m] = -1.0
        cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(n_in)]
        P = sparse.csc_matrix((n_var, n_var))
        result = clarabel.DefaultSolver(P, cost, A, b, cones, self.settings).solve()
        status = str(result.status)
        if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
            return None
        if status not in ("Solved", "AlmostSolved"):
            raise RuntimeError(f"stability LP: Clarabel returned {status}")
        return np.array(result.x)

    def _solve_daqp(self, gens, moments, T, gravity_a):
        """The same LP block by block (the blocks share no variable), each a small DAQP solve.

        DAQP is an active-set QP solver; with a zero Hessian and proximal regularisation it solves
        these LPs exactly (tests compare it with the single Clarabel LP).  Only the margins of blocks
        1..2N are returned (their forces are not needed).
        """
        m, N, W = gens.shape[1], self.directions, self.weight
        width = m + 1
        balance = np.zeros((6, width))
        balance[:, :m] = np.vstack([gens, moments])
        rhs = np.concatenate([W * np.array([0.0, 0.0, 1.0]), np.zeros(3)])
        x = np.zeros((2 * N + 1) * width)
        # block 0: min t  s.t. balance, |g_a - T lambda| <= t tau_max, lambda >= 0, t >= 0
        n_a = len(gravity_a)
        torque = np.zeros((2 * n_a, width))
        torque[:n_a, :m], torque[n_a:, :m] = -T, T
        torque[:, m] = -np.concatenate([self.effort, self.effort])
        cost = np.zeros(width)
        cost[m] = 1.0
        lower = np.zeros(width)
        nominal = _daqp_lp(cost, lower, np.full(width, _BIG), balance, rhs, torque,
                           np.concatenate([-gravity_a, gravity_a]))
        if nominal is None:
            return None
        x[:width] = nominal
        # blocks 1..2N through their duals.  A block  max s  s.t.  B lambda + s col = r, lambda >= 0,
        # s <= cap  has the dual  min r.y + cap w  s.t.  B^T y >= 0, col.y + w = 1, w >= 0:  7 variables
        # instead of m + 1, and the same optimum (the nominal block being feasible, every block is
        # feasible at s = 0 and bounded by its cap, so both optima exist and are equal).
        B = balance[:, :m]
        dual_rows = np.zeros((m + 1, 7))
        dual_rows[:m, :6] = B.T
        dual_rows[m, 6] = 1.0
        H = np.zeros((7, 7))
        upper = np.concatenate([np.full(7, _BIG), np.full(m, _BIG), [1.0]])
        lower = np.concatenate([np.full(6, -_BIG), [0.0], np.zeros(m), [1.0]])
        sense = np.concatenate([np.zeros(7 + m, np.int32), [5]]).astype(np.int32)
        cost = np.concatenate([rhs, [0.0]])
        blocks = 2 * N if self.com_margin else N
        if not self.com_margin:
            x[width * np.arange(N + 1, 2 * N + 1) + m] = np.nan
        for block, column, cap in zip(range(1, blocks + 1), self.block_columns, self.block_caps):
            dual_rows[m, :6] = column
            cost[6] = cap
            y, value, flag, _ = daqp.solve(H, cost, dual_rows, upper, lower, sense, eps_prox=_DUAL_PROX)
            if flag >= 0:
                x[block * width + m] = float(cost @ y)
                continue
            # numerical trouble in the dual: the primal block itself (max s, s <= cap)
            balance[:, m] = column
            primal_cost = np.zeros(width)
            primal_cost[m] = -1.0
            primal = _daqp_lp(primal_cost, np.concatenate([np.zeros(m), [-_BIG]]),
                              np.concatenate([np.full(m, _BIG), [cap]]), balance, rhs)
            if primal is None:
                return None
            x[block * width + m] = primal[m]
        return x

    def _result(self, x, gens, T, gravity_a, n_contacts) -> StabilityResult:
        m, N = gens.shape[1], self.directions
        width = m + 1
        lam = np.maximum(x[:m], 0.0)
        forces = (gens * lam).reshape(3, n_contacts, self.edges).sum(axis=2).T
        torques = gravity_a - T @ lam
        ratio = float(np.max(np.abs(torques) / self.effort)) if len(torques) else 0.0
        margins = x[width * np.arange(1, N + 1) + m]
        com_margins = x[width * np.arange(N + 1, 2 * N + 1) + m]
        within = ratio <= 1.0 + 1e-6
        return StabilityResult("stable" if within else "torque_limit", within,
                               float(margins.min()), float(np.min(com_margins)), ratio,
                               margins, com_margins, forces, torques)

    def _no_equilibrium(self, n_contacts: int) -> StabilityResult:
        N = self.directions
        return StabilityResult("no_equilibrium", False, 0.0, float("nan"), float("inf"),
                               np.zeros(N), np.full(N, np.nan), np.zeros((n_contacts, 3)),
                               np.full(len(self.actuated_v), np.nan))


_BIG = 1e20  # DAQP's "no bound"
_PROX = 1e-6  # DAQP's proximal weight for the nominal LP: fewest outer iterations, same optimum as Clarabel
_DUAL_PROX = 1e-2  # ... for the 7-variable dual LPs: exact optima (1e-6 leaves errors of 1e-6 relative)


def _daqp_lp(cost, lower, upper, A_eq, b_eq, G=None, h=None):
    """min cost.x  s.t. lower <= x <= upper, A_eq x = b_eq, G x <= h  (None when infeasible)."""
    n = len(cost)
    rows = [A_eq] + ([G] if G is not None and len(G) else [])
    up = [upper, b_eq] + ([h] if G is not None and len(G) else [])
    low = [lower, b_eq] + ([np.full(len(h), -_BIG)] if G is not None and len(G) else [])
    sense = np.concatenate([np.zeros(n, np.int32), np.full(len(b_eq), 5, np.int32),
                            np.zeros(len(h) if G is not None and len(G) else 0, np.int32)])
    x, _, flag, _ = daqp.solve(np.zeros((n, n)), np.asarray(cost, float), np.ascontiguousarray(np.vstack(rows)),
                               np.concatenate(up), np.concatenate(low), sense, eps_prox=_PROX)
    if flag < 0:
        return None
    return np.asarray(x)
