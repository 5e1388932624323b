"""The human's scene: the floor (z = 0) and the table, an axis-aligned box in the obstacle frame.

The box spans x in [0, depth], y in [-width/2, width/2], z in [0, height]
(DESIGN.md "Scene").  Distances are signed: negative inside the box or below
the floor.
"""

from __future__ import annotations

import numpy as np

SURFACES = ("floor", "obstacle_top", "obstacle_front", "obstacle_back", "obstacle_left", "obstacle_right")
SURFACE_NORMALS = {
    "floor": (0.0, 0.0, 1.0), "obstacle_top": (0.0, 0.0, 1.0), "obstacle_front": (-1.0, 0.0, 0.0),
    "obstacle_back": (1.0, 0.0, 0.0), "obstacle_left": (0.0, 1.0, 0.0), "obstacle_right": (0.0, -1.0, 0.0),
}


class TableScene:
    def __init__(self, depth: float, width: float, height: float):
        self.size = np.array([depth, width, height], dtype=float)
        self.lo = np.array([0.0, -width / 2, 0.0])
        self.hi = np.array([depth, width / 2, height])

    def box_distance(self, points: np.ndarray):
        """Signed distance of points (N,3) to the box and the outward unit normal at the nearest point."""
        p = np.atleast_2d(points)
        nearest = np.clip(p, self.lo, self.hi)
        delta = p - nearest
        outside = np.linalg.norm(delta, axis=1)
        dist = outside.copy()
        normal = np.zeros_like(p)
        out = outside > 1e-12
        normal[out] = delta[out] / outside[out, None]
        if np.any(~out):   # inside: the nearest face decides
            inner = p[~out]
            gaps = np.concatenate([inner - self.lo, self.hi - inner], axis=1)   # -x,-y,-z,+x,+y,+z faces
            gaps[:, 2] = np.inf   # the bottom rests on the floor: never push out through it
            face = np.argmin(gaps, axis=1)
            dist[~out] = -gaps[np.arange(len(inner)), face]
            n = np.zeros_like(inner)
            n[np.arange(len(inner)), face % 3] = np.where(face < 3, -1.0, 1.0)
            normal[~out] = n
        return dist, normal

    def distance(self, points: np.ndarray):
        """Signed distance to the nearer of floor and box, with its outward normal."""
        p = np.atleast_2d(points)
        d_box, n_box = self.box_distance(p)
        d_floor = p[:, 2]
        use_floor = d_floor < d_box
        dist = np.where(use_floor, d_floor, d_box)
        normal = np.where(use_floor[:, None], np.array([0.0, 0.0, 1.0]), n_box)
        return dist, normal

    def surface_of(self, point) -> str:
        """Name of the surface nearest to a point (the one it touches when in contact)."""
        p = np.asarray(point, float)
        candidates = {
            "floor": abs(p[2]) if not self._inside_xy(p) else np.inf,
            "obstacle_top": self._face_distance(p, 2, self.hi[2]),
            "obstacle_front": self._face_distance(p, 0, self.lo[0]),
            "obstacle_back": self._face_distance(p, 0, self.hi[0]),
            "obstacle_left": self._face_distance(p, 1, self.hi[1]),
            "obstacle_right": self._face_distance(p, 1, self.lo[1]),
        }
        return min(candidates, key=candidates.get)

    def surface_distance(self, point, surface: str) -> float:
        """Signed distance from a point to one named surface (its plane, clipped to the face)."""
        p = np.asarray(point, float)
        if surface == "floor":
            return float(p[2])
        axis, value, sign = {"obstacle_top": (2, self.hi[2], 1), "obstacle_front": (0, self.lo[0], -1),
                             "obstacle_back": (0, self.hi[0], 1), "obstacle_left": (1, self.hi[1], 1),
                             "obstacle_right": (1, self.lo[1], -1)}[surface]
        plane = sign * (p[axis] - value)
        q = np.clip(p, self.lo, self.hi)
        q[axis] = value
        lateral = np.linalg.norm(np.delete(p - q, axis))
        return float(np.hypot(plane, lateral)) if lateral > 0 else float(plane)

    def _inside_xy(self, p) -> bool:
        return bool(self.lo[0] <= p[0] <= self.hi[0] and self.lo[1] <= p[1] <= self.hi[1])

    def _face_distance(self, p, axis, value) -> float:
        q = np.clip(p, self.lo, self.hi)
        q[axis] = value
        return float(np.linalg.norm(p - q))
