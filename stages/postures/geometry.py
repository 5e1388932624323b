"""The robot scene as the posture problem sees it: surfaces, collision model, contact geometry.

Surfaces.  The robot obstacle frame has the floor at z = 0 and the obstacle
an axis-aligned box, near face x = 0, spanning x in [0, depth], centred on
y = 0, top at z = height.  A `Surface` is one plane of it with its outward
normal, two tangent axes and the rectangle of the face (the floor is
unbounded).  Contact targets live in a surface's tangent coordinates (u, v),
so placement moves them without ever leaving the plane.

Contact geometry.  A foot is a 6D contact: its sole frame flat on the
surface, and four point forces at the sole's corners for the stability
measure.  Hands, elbows and knees are 3D points (their contact frame's
origin) with one point force.  A contact link's touching shape may touch its
surface (the non-penetration rows of stages.ik.non_penetration); every other shape
keeps clear of the floor and the obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcplan.errors import StageError
from stages.ik import CollisionModel, box_obstacle, floor_obstacle, robot_shapes
from stages.stability import ContactPoint, rectangle_corners

FLOOR, OBSTACLE = "floor", "obstacle"
FEET = ("LFoot", "RFoot")
UNBOUNDED = 1e3  # m, the floor's half extent in its tangent coordinates


@dataclass(frozen=True)
class Surface:
    name: str                 # floor, top, front, back, left, right
    obstacle: str             # the collision obstacle it belongs to (FLOOR or OBSTACLE)
    origin: np.ndarray        # a point of the plane, world (m)
    normal: np.ndarray        # outward unit normal
    u: np.ndarray             # tangent axes (unit, u x v = normal)
    v: np.ndarray
    u_range: tuple            # extent of the face in (u, v) coordinates from origin (m)
    v_range: tuple

    def point(self, uv) -> np.ndarray:
        return self.origin + uv[0] * self.u + uv[1] * self.v

    def coordinates(self, p) -> np.ndarray:
        d = np.asarray(p, float) - self.origin
        return np.array([d @ self.u, d @ self.v])

    def height(self, p) -> float:
        """Signed distance of a point above the plane (m)."""
        return float((np.asarray(p, float) - self.origin) @ self.normal)

    def edge_distance(self, uv) -> float:
        """Distance of (u, v) inside the face's rectangle to its nearest edge (negative outside)."""
        return float(min(uv[0] - self.u_range[0], self.u_range[1] - uv[0],
                         uv[1] - self.v_range[0], self.v_range[1] - uv[1]))

    def clamp(self, uv, margins) -> np.ndarray:
        """(u, v) kept inside the face, `margins` (u_low, u_high, v_low, v_high) from its edges (m)."""
        lo_u, hi_u = self.u_range[0] + margins[0], self.u_range[1] - margins[1]
        lo_v, hi_v = self.v_range[0] + margins[2], self.v_range[1] - margins[3]
        return np.array([np.clip(uv[0], lo_u, max(lo_u, hi_u)), np.clip(uv[1], lo_v, max(lo_v, hi_v))])


def surfaces(obstacle_size) -> dict[str, Surface]:
    depth, width, height = (float(s) for s in obstacle_size)
    half = 0.5 * width
    ex, ey, ez = np.eye(3)
    big = (-UNBOUNDED, UNBOUNDED)
    return {
        "floor": Surface("floor", FLOOR, np.zeros(3), ez, ex, ey, big, big),
        "top": Surface("top", OBSTACLE, np.array([0.0, 0.0, height]), ez, ex, ey, (0.0, depth), (-half, half)),
        "front": Surface("front", OBSTACLE, np.zeros(3), -ex, ey, ez, (-half, half), (0.0, height)),
        "back": Surface("back", OBSTACLE, np.array([depth, 0.0, 0.0]), ex, -ey, ez, (-half, half), (0.0, height)),
        "left": Surface("left", OBSTACLE, np.array([0.0, half, 0.0]), ey, ex, ez, (0.0, depth), (0.0, height)),
        "right": Surface("right", OBSTACLE, np.array([0.0, -half, 0.0]), -ey, -ex, ez, (-depth, 0.0), (0.0, height)),
    }


def surface_key(name: str) -> str:
    """The contacts stage says obstacle_top, the retarget stage may say top: one key for both."""
    return str(name).removeprefix("obstacle_")


def lookup_surface(table: dict[str, Surface], name: str, stage: int, link: str) -> Surface:
    key = surface_key(name)
    if key not in table:
        raise StageError(f"C{stage} {link}: unknown contact surface '{name}'", stage="postures")
    return table[key]


def collision_model(robot, obstacle_size) -> CollisionModel:
    """COMAN's shapes, the floor half-space and the obstacle box; self pairs from contacts.yaml."""
    depth, width, height = (float(s) for s in obstacle_size)
    obstacles = [floor_obstacle(FLOOR), box_obstacle(OBSTACLE, (depth, width, height),
                                                     (0.5 * depth, 0.0, 0.5 * height))]
    return CollisionModel(robot_shapes(robot.shapes), obstacles, robot.self_collision_pairs)


def contact_pairs(robot, links_on: dict[str, Surface]) -> list[tuple[str, str]]:
    """(touching shape, obstacle) of every link in contact: those pairs may touch."""
    return sorted({(robot.contact_links[link].shape, s.obstacle) for link, s in links_on.items()})


def sole_corners(robot, foot: str) -> list[np.ndarray]:
    """The sole rectangle's corners in the sole frame (from the foot's collision box)."""
    shape = robot.shape(foot)
    frame = robot.model.frames[robot.contact_links[foot].frame_id]
    centre = frame.placement.actInv(shape.placement.translation)
    return rectangle_corners(shape.size[0], shape.size[1], centre=(centre[0], centre[1]))


def stability_contacts(robot, data, links_on: dict[str, Surface], corners: dict) -> list[ContactPoint]:
    """Point forces of the current posture's contacts: sole corners for feet, the frame origin otherwise."""
    points = []
    model = robot.model
    for link, surface in links_on.items():
        contact = robot.contact_links[link]
        pose = data.oMf[contact.frame_id]
        joint = model.frames[contact.frame_id].parentJoint
        local = corners[link] if link in FEET else [np.zeros(3)]
        points += [ContactPoint(f"{link}:{k}", joint, pose.act(p), surface.normal) for k, p in enumerate(local)]
    return points
