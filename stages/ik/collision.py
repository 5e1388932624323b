"""Distances between robot shapes and to the environment, and their gradients.

A robot shape is a geometry fixed to a joint's body (placement in the joint
frame); an obstacle is a geometry fixed in the world (the floor as a thin wide
box, the obstacle box).  Distances are signed (negative = overlap) and come
with the two nearest points in world coordinates:

- any pair through FCL (python-fcl 0.7 returns the nearest points in world
  coordinates; signed distance is requested so that overlapping shapes report
  their depth instead of -1);
- capsule-capsule pairs, the bulk of the self-collision pairs, in one
  vectorised segment-segment computation (exact for capsules: the distance of
  the axis segments minus both radii; tests check it against FCL), because a
  Python round trip to FCL per pair costs more than the whole QP;
- capsules and boxes against a half-space (the floor) in closed form, one row
  per support point (capsule segment ends, box corners): a flat sole is then
  constrained at all four corners, not only at whichever is lowest;
- capsules and boxes against a box obstacle: FCL's nearest pair, plus one row
  per support point against the box in closed form.  FCL gives one witness
  pair; a sole lying parallel to the obstacle's top, or a shin along its edge,
  can turn about that point and sink its other end in while the single row
  sees no approach.  Each extra row is the exact distance of a part of the
  shape, so the smallest row is still the shape's distance.

A broad phase culls first: with a bounding sphere per shape (about its centre),
every pair, self or obstacle, that cannot be closer than the caller's influence
distance is dropped in one vectorised pass before any narrow phase runs, so the
hundreds of far self-collision pairs cost a norm each and give no rows.

The unit normal n points from the second body to the first, so that
d' = n . (v_p1 - v_p2), the distance gradient.  For overlapping shapes FCL's
points are swapped across the contact, hence the sign flip.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np
import pinocchio as pin

from stages.ik.kinematics import Kinematics

_REQUEST = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
WORLD = -1  # "joint" of an obstacle


@dataclass
class RobotShape:
    """A collision geometry carried by a joint's body."""

    name: str
    parent_joint: int
    placement: pin.SE3          # shape pose in the joint frame (a capsule's axis is its local z)
    geometry: object            # fcl.Capsule, fcl.Box, ...
    fcl_object: fcl.CollisionObject = field(init=False, repr=False)

    def __post_init__(self):
        self.fcl_object = fcl.CollisionObject(self.geometry, fcl.Transform())

    @property
    def is_capsule(self) -> bool:
        return isinstance(self.geometry, fcl.Capsule)

    def bounding_radius(self) -> float:
        g = self.geometry
        if isinstance(g, fcl.Capsule):
            return 0.5 * g.lz + g.radius
        if isinstance(g, fcl.Box):
            return 0.5 * float(np.linalg.norm(g.side))
        if isinstance(g, fcl.Sphere):
            return g.radius
        return np.inf  # unknown shape: never culled


@dataclass
class Obstacle:
    """A collision geometry fixed in the world."""

    name: str
    pose: pin.SE3
    geometry: object
    fcl_object: fcl.CollisionObject = field(init=False, repr=False)

    def __post_init__(self):
        self.fcl_object = fcl.CollisionObject(
            self.geometry, fcl.Transform(self.pose.rotation, self.pose.translation))

    def lower_bound_distance(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """A lower bound of the distance to spheres (centres N x 3): exact for boxes and half-spaces."""
        if isinstance(self.geometry, fcl.Halfspace):
            normal, offset = self.plane()
            return centres @ normal - offset - radii
        if not isinstance(self.geometry, fcl.Box):
            return np.zeros(len(centres))
        local = (centres - self.pose.translation) @ self.pose.rotation
        outside = np.maximum(np.abs(local) - 0.5 * np.asarray(self.geometry.side), 0.0)
        return np.linalg.norm(outside, axis=1) - radii


    def plane(self) -> tuple[np.ndarray, float]:
        """World normal n and offset c of a half-space obstacle {x : n.x <= c}."""
        normal = self.pose.rotation @ np.asarray(self.geometry.n, float)
        return normal, float(self.geometry.d) + float(normal @ self.pose.translation)


def floor_obstacle(name: str = "floor", height: float = 0.0) -> Obstacle:
    """The half-space z <= height (distances to it are computed in closed form)."""
    return Obstacle(name, pin.SE3.Identity(), fcl.Halfspace(np.array([0.0, 0.0, 1.0]), float(height)))


def box_obstacle(name: str, size, centre) -> Obstacle:
    """An axis-aligned box (size x, y, z in m) centred at `centre` (world)."""
    return Obstacle(name, pin.SE3(np.eye(3), np.asarray(centre, float)), fcl.Box(*map(float, size)))


def robot_shapes(shapes) -> list[RobotShape]:
    """RobotShapes from any objects with name, parent_joint, placement and geometry (e.g. a model loader's)."""
    return [RobotShape(s.name, s.parent_joint, s.placement, s.geometry) for s in shapes]


@dataclass
class Distances:
    """Signed distances of a list of pairs, as arrays (one row per pair)."""

    pairs: list[tuple[str, str]]
    distance: np.ndarray       # N
    point_first: np.ndarray    # N x 3, world
    point_second: np.ndarray   # N x 3, world
    normal: np.ndarray         # N x 3, unit, from second towards first (zero when undefined)
    joint_first: np.ndarray    # N joint ids
    joint_second: np.ndarray   # N joint ids, WORLD for an obstacle
    index: np.ndarray | None = None  # N positions in the evaluated pair list

    @staticmethod
    def empty() -> "Distances":
        z3 = np.zeros((0, 3))
        return Distances([], np.zeros(0), z3, z3, z3, np.zeros(0, int), np.zeros(0, int), np.zeros(0, int))

    @staticmethod
    def concatenate(parts: list["Distances"]) -> "Distances":
        parts = [p for p in parts if len(p.pairs)]
        if not parts:
            return Distances.empty()
        return Distances(sum((p.pairs for p in parts), []),
                         *(np.concatenate([getattr(p, k) for p in parts]) for k in
                           ("distance", "point_first", "point_second", "normal", "joint_first", "joint_second",
                            "index")))

    def __len__(self):
        return len(self.pairs)

    def subset(self, mask: np.ndarray) -> "Distances":
        keep = np.flatnonzero(mask)
        return Distances([self.pairs[k] for k in keep], self.distance[keep], self.point_first[keep],
                         self.point_second[keep], self.normal[keep], self.joint_first[keep],
                         self.joint_second[keep], self.index[keep])

    def minimum(self) -> float:
        return float(self.distance.min()) if len(self) else float("inf")


def _normals(distance: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    delta = p1 - p2
    length = np.linalg.norm(delta, axis=1)
    sign = np.where(distance >= 0, 1.0, -1.0)
    safe = np.where(length > 1e-12, length, 1.0)
    return np.where((length > 1e-12)[:, None], delta * (sign / safe)[:, None], 0.0)


def _segment_closest(a0, a1, b0, b1):
    """Closest points of segment pairs (each N x 3), clamped parameters (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    vectors = np.stack([d1, d2, r])                          # 3 x N x 3
    gram = np.einsum("kni,lni->kln", vectors, vectors)       # every dot product in one call
    a, b, c, e, f = gram[0, 0], gram[0, 1], gram[0, 2], gram[1, 1], gram[1, 2]
    denom = a * e - b * b
    crossing = denom > 1e-12 * a * e                         # not parallel
    s = np.minimum(np.maximum((b * f - c * e) / np.where(crossing, denom, 1.0), 0.0), 1.0) * crossing
    t = (b * s + f) / np.maximum(e, 1e-30)
    t_clamped = np.minimum(np.maximum(t, 0.0), 1.0)
    s = np.where(t_clamped != t, np.minimum(np.maximum((b * t_clamped - c) / np.maximum(a, 1e-30), 0.0), 1.0), s)
    return a0 + d1 * s[:, None], b0 + d2 * t_clamped[:, None]


def _support_points(geometry) -> np.ndarray | None:
    """The points of a shape that can be nearest to a plane (shape frame), None for other shapes."""
    if isinstance(geometry, fcl.Capsule):
        return np.array([[0.0, 0.0, -0.5 * geometry.lz], [0.0, 0.0, 0.5 * geometry.lz]])
    if isinstance(geometry, fcl.Box):
        half = 0.5 * np.asarray(geometry.side, float)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    return None


class CollisionModel:
    """Robot shapes, world obstacles and the pairs to check between them.

    self_pairs:     (shape name, shape name)
    obstacle_pairs: (shape name, obstacle name); default every shape against every obstacle
    """

    def __init__(self, shapes: list[RobotShape], obstacles: list[Obstacle] = (),
                 self_pairs=(), obstacle_pairs=None):
        self.shape_list = list(shapes)
        self.shapes = {s.name: s for s in shapes}
        self.index = {s.name: i for i, s in enumerate(shapes)}
        self.obstacles = {o.name: o for o in obstacles}
        self.self_pairs = [tuple(p) for p in self_pairs]
        if obstacle_pairs is None:
            obstacle_pairs = [(s.name, o.name) for s in shapes for o in obstacles]
        self.obstacle_pairs = [tuple(p) for p in obstacle_pairs]
        for a, b in self.self_pairs:
            if a not in self.shapes or b not in self.shapes:
                raise KeyError(f"self-collision pair ({a}, {b}) names an unknown shape")
        for a, b in self.obstacle_pairs:
            if a not in self.shapes or b not in self.obstacles:
                raise KeyError(f"obstacle pair ({a}, {b}) names an unknown shape or obstacle")
        self._joints = np.array([s.parent_joint for s in shapes], int)
        self._joint_list = [int(j) for j in self._joints]
        self._radii = np.array([s.geometry.radius if s.is_capsule else 0.0 for s in shapes])
        self._half_lengths = np.array([0.5 * s.geometry.lz if s.is_capsule else 0.0 for s in shapes])
        self._bounding = np.array([s.bounding_radius() for s in shapes])
        self._local_rot = np.array([s.placement.rotation for s in shapes])
        self._local_pos = np.array([s.placement.translation for s in shapes])
        # a box's corners (8 x 3, shape frame) and a capsule's segment ends (2 x 3, + radius): the candidate
        # nearest points to a plane
        self._support = [_support_points(s.geometry) for s in shapes]
        # each shape reads the world pose of its joint from one stacked array
        self._distinct_joints = sorted(set(self._joint_list))
        slot = {j: k for k, j in enumerate(self._distinct_joints)}
        self._joint_slot = np.array([slot[j] for j in self._joint_list], int)
        self._groups = {}  # cached plans of pair lists
        self.rotations = self.positions = None
        self._fcl_placed = set()

    # -- placement -----------------------------------------------------------------------
    def place(self, kin: Kinematics) -> None:
        """World pose of every shape for the current configuration (FCL objects are moved lazily)."""
        oMi = kin.data.oMi
        joint_poses = np.array([oMi[j].homogeneous for j in self._distinct_joints])[self._joint_slot]
        joint_rot = joint_poses[:, :3, :3]
        self.rotations = joint_rot @ self._local_rot
        self.positions = joint_poses[:, :3, 3] + (joint_rot @ self._local_pos[:, :, None])[:, :, 0]
        self._fcl_placed = set()

    def _placed_object(self, i: int) -> fcl.CollisionObject:
        """Shape i's FCL object at its current world pose (moved at most once per `place`)."""
        obj = self.shape_list[i].fcl_object
        if i not in self._fcl_placed:
            obj.setRotation(self.rotations[i])
            obj.setTranslation(self.positions[i])
            self._fcl_placed.add(i)
        return obj

    def _fcl(self, name: str) -> fcl.CollisionObject:
        if name in self.obstacles:
            return self.obstacles[name].fcl_object
        return self._placed_object(self.index[name])

    # -- distances ------------------------------------------------------------------------
    def plan(self, pairs) -> "PairPlan":
        """A precompiled evaluation of a fixed list of (shape, shape or obstacle) pairs."""
        return PairPlan(self, pairs)

    def self_distances(self) -> Distances:
        return self._cached_plan(tuple(self.self_pairs)).evaluate()

    def obstacle_distances(self, pairs=None, within: float = np.inf) -> Distances:
        """Distances of shape-obstacle pairs; with `within`, pairs whose bound exceeds it are skipped."""
        pairs = self.obstacle_pairs if pairs is None else pairs
        return self._cached_plan(tuple(pairs)).evaluate(within)

    def fcl_distances(self, pairs) -> Distances:
        """Any pairs through FCL only (the reference for the closed forms)."""
        return self._cached_plan(tuple(pairs), closed_forms=False).evaluate()

    def pair_distance(self, first: str, second: str) -> Distances:
        return self.fcl_distances([(first, second)])

    def _cached_plan(self, pairs: tuple, closed_forms: bool = True) -> "PairPlan":
        key = (pairs, closed_forms)
        if key not in self._groups:
            self._groups[key] = PairPlan(self, pairs, closed_forms)
        return self._groups[key]

    # -- gradients ------------------------------------------------------------------------
    def distance_jacobians(self, kin: Kinematics, d: Distances) -> np.ndarray:
        """N x nv: row k = n_k . (J_p1 - J_p2), the rate of change of pair k's distance."""
        rows = kin.point_jacobian_rows(d.joint_first, d.point_first, d.normal)
        moving = d.joint_second != WORLD
        if moving.any():
            rows[moving] -= kin.point_jacobian_rows(d.joint_second[moving], d.point_second[moving],
                                                    d.normal[moving])
        return rows


class PairPlan:
    """Distances of a fixed pair list, split once into the fastest method per pair.

    capsule-capsule: vectorised segment distance; shape-half-space and shape-box support points: closed
    forms; everything else: FCL.  When the caller only needs pairs closer than `within` (the dampers'
    influence distances), a broad phase first drops every pair whose bounding spheres (one per shape,
    about its centre) are farther apart than that, in one vectorised pass over all pairs: far pairs then
    cost one subtraction and a norm each, and give no rows.
    """

    def __init__(self, model: CollisionModel, pairs, closed_forms: bool = True):
        self.model = model
        self.names = [tuple(p) for p in pairs]
        capsules, planes, boxes, others = [], {}, {}, []
        for k, (a, b) in enumerate(self.names):
            first, support = model.shapes[a], model._support[model.index[a]]
            obstacle = model.obstacles.get(b)
            if closed_forms and b in model.shapes and first.is_capsule and model.shapes[b].is_capsule:
                capsules.append(k)
            elif closed_forms and obstacle is not None and support is not None and \
                    isinstance(obstacle.geometry, fcl.Halfspace):
                # grouped by obstacle and by the number of support points (2 for capsules, 8 for boxes)
                planes.setdefault((b, len(support)), []).append(k)
            else:
                others.append(k)
                if closed_forms and obstacle is not None and support is not None and \
                        isinstance(obstacle.geometry, fcl.Box):
                    # support points against a box obstacle, besides FCL's nearest pair
                    boxes.setdefault((b, len(support)), []).append(k)
        self.first = np.array([model.index[a] for a, _ in self.names], int).reshape(-1)
        self.second = np.array([model.index.get(b, -1) for _, b in self.names], int).reshape(-1)
        self.capsule_k = np.array(capsules, int)
        self.planes = [(model.obstacles[b].plane(), *self._with_support(ks)) for (b, _), ks in planes.items()]
        self.boxes = [(model.obstacles[b], *self._with_support(ks)) for (b, _), ks in boxes.items()]
        self.other_k = np.array(others, int)
        self.other_fixed = [model.obstacles[b].fcl_object if b in model.obstacles else None for _, b in self.names]
        # the broad phase's groups: shape-shape pairs, and the pairs of each obstacle
        self.shape_rows = np.flatnonzero(self.second >= 0)
        self.obstacle_rows = [(model.obstacles[name], np.array([k for k, (_, b) in enumerate(self.names)
                                                                 if b == name], int))
                              for name in sorted({b for _, b in self.names if b in model.obstacles})]
        joints = model._joints
        self.joint_first = joints[self.first] if len(self.first) else np.zeros(0, int)
        self.joint_second = np.where(self.second >= 0, joints[np.maximum(self.second, 0)], WORLD) \
            if len(self.second) else np.zeros(0, int)

    def _with_support(self, ks: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """A group's pair positions and its shapes' support points (n x K x 3, shape frames)."""
        return np.array(ks, int), np.array([self.model._support[self.model.index[self.names[k][0]]] for k in ks])

    def bounds(self) -> np.ndarray:
        """A lower bound of every pair's distance from the bounding spheres of its shapes (placed)."""
        m = self.model
        centres, radii = m.positions[self.first], m._bounding[self.first]
        out = np.empty(len(self.names))
        rows = self.shape_rows
        if len(rows):
            second = self.second[rows]
            gap = centres[rows] - m.positions[second]
            out[rows] = np.sqrt((gap * gap).sum(axis=1)) - radii[rows] - m._bounding[second]
        for obstacle, rows in self.obstacle_rows:
            out[rows] = obstacle.lower_bound_distance(centres[rows], radii[rows])
        return out

    def evaluate(self, within: float | np.ndarray = np.inf) -> Distances:
        """Distances of every pair; pairs whose bound exceeds `within` (m, scalar or per pair) are left out."""
        m = self.model
        limit = np.broadcast_to(within, (len(self.names),))
        near = self.bounds() < limit if np.isfinite(limit).any() else None

        def kept(ks: np.ndarray) -> np.ndarray | slice:
            """Which of a group's pairs the broad phase keeps."""
            return slice(None) if near is None else near[ks]

        ks, ds, p1s, p2s, ns = [], [], [], [], []
        capsules = self.capsule_k[kept(self.capsule_k)]
        if len(capsules):
            d, p1, p2, n = _capsule_pair_distances(m, self.first[capsules], self.second[capsules])
            ks.append(capsules); ds.append(d); p1s.append(p1); p2s.append(p2); ns.append(n)
        for (normal, offset), group, support in self.planes:
            keep = kept(group)
            group, support = group[keep], support[keep]
            if len(group):
                d, p1, p2 = _plane_distances(m, normal, offset, self.first[group], support)
                ks.append(np.repeat(group, support.shape[1])); ds.append(d); p1s.append(p1); p2s.append(p2)
                ns.append(np.broadcast_to(normal, p1.shape))
        for obstacle, group, support in self.boxes:
            keep = kept(group)
            group, support = group[keep], support[keep]
            if len(group):
                d, p1, p2, n = _box_distances(m, obstacle, self.first[group], support)
                ks.append(np.repeat(group, support.shape[1])); ds.append(d); p1s.append(p1); p2s.append(p2)
                ns.append(n)
        others = self.other_k[kept(self.other_k)]
        if len(others):
            d, p1, p2 = np.empty(len(others)), np.empty((len(others), 3)), np.empty((len(others), 3))
            placed = m._placed_object
            for row, k in enumerate(others.tolist()):
                second = self.second[k]
                result = fcl.DistanceResult()
                d[row] = fcl.distance(placed(self.first[k]), placed(second) if second >= 0 else self.other_fixed[k],
                                      _REQUEST, result)
                p1[row], p2[row] = result.nearest_points
            ks.append(others); ds.append(d); p1s.append(p1); p2s.append(p2); ns.append(_normals(d, p1, p2))
        if not ks:
            return Distances.empty()
        order = np.concatenate(ks)
        return Distances(list(map(self.names.__getitem__, order.tolist())), np.concatenate(ds),
                         np.concatenate(p1s), np.concatenate(p2s), np.concatenate(ns), self.joint_first[order],
                         self.joint_second[order], order)


def _capsule_pair_distances(m: CollisionModel, ia: np.ndarray, ib: np.ndarray):
    both = np.concatenate([ia, ib])
    centres = m.positions[both]
    axis = m.rotations[both, :, 2] * m._half_lengths[both, None]
    ends0, ends1 = centres - axis, centres + axis
    n = len(ia)
    ca, cb = _segment_closest(ends0[:n], ends1[:n], ends0[n:], ends1[n:])
    delta = ca - cb
    centre_distance = np.sqrt((delta * delta).sum(axis=1))
    direction = delta / np.maximum(centre_distance, 1e-12)[:, None]
    ra, rb = m._radii[ia], m._radii[ib]
    normal = direction * (centre_distance > 1e-12)[:, None]
    return centre_distance - ra - rb, ca - ra[:, None] * direction, cb + rb[:, None] * direction, normal


def _support_in_world(m: CollisionModel, idx: np.ndarray, support: np.ndarray) -> np.ndarray:
    """The support points (n x K x 3, shape frames) of shapes idx at their current world poses."""
    return m.positions[idx][:, None, :] + support @ m.rotations[idx].transpose(0, 2, 1)


def _plane_distances(m: CollisionModel, normal: np.ndarray, offset: float, idx: np.ndarray, support: np.ndarray):
    """Every support point of every shape against a half-space: one row per point (a box's 8 corners, a
    capsule's 2 segment ends less the radius), so that a flat sole is held at all its corners."""
    points = _support_in_world(m, idx, support)                                             # n x K x 3
    radii = m._radii[idx][:, None]
    heights = points @ normal - offset - radii                                              # n x K
    nearest = points - (radii[:, :, None] * normal)
    distance = heights.ravel()
    p1 = nearest.reshape(-1, 3)
    return distance, p1, p1 - distance[:, None] * normal


def _box_distances(m: CollisionModel, obstacle: Obstacle, idx: np.ndarray, support: np.ndarray):
    """Every support point of every shape against a box obstacle (signed point-box distance less the
    capsule radius): one row per point, each the exact distance of that corner or end sphere."""
    points = _support_in_world(m, idx, support).reshape(-1, 3)
    radii = np.repeat(m._radii[idx], support.shape[1])
    rotation, centre = obstacle.pose.rotation, obstacle.pose.translation
    half = 0.5 * np.asarray(obstacle.geometry.side, float)
    local = (points - centre) @ rotation
    excess = np.abs(local) - half
    outside = excess.max(axis=1) > 0.0
    clamped = np.clip(local, -half, half)
    # inside: the nearest face is the one of largest (least negative) excess
    axis = np.argmax(excess, axis=1)
    face = local.copy()
    rows = np.arange(len(local))
    face[rows, axis] = np.sign(local[rows, axis]) * half[axis]
    nearest_local = np.where(outside[:, None], clamped, face)
    gap = local - nearest_local
    length = np.linalg.norm(gap, axis=1)
    outward = np.zeros_like(local)
    outward[rows, axis] = np.where(local[rows, axis] >= 0.0, 1.0, -1.0)
    normal_local = np.where(outside[:, None], gap / np.maximum(length, 1e-12)[:, None], outward)
    normal = normal_local @ rotation.T
    distance = np.where(outside, length, excess[rows, axis]) - radii
    nearest = nearest_local @ rotation.T + centre
    return distance, points - radii[:, None] * normal, nearest, normal
