"""The robot scene as the planner sees it: obstacles, contact surfaces, limbs and contact points.

- Obstacles: the floor (half-space z <= 0) and the robot obstacle box of
  scene.yaml (near face x = 0, centred on y = 0, top at z = height).
- A contact link touches one surface; its touching shape (models/coman/contacts.yaml)
  may touch that surface's obstacle, every other shape keeps clear.
- A limb is the chain of joints from a contact link up to the first branching
  joint (shoulder or hip), with every joint below the link: the shapes that
  move when that link is moved (a knee's limb holds its foot).
- Contact points for the stability measure: a foot (its touching shape is a
  box) pushes at the four corners of its sole, other links at their contact frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np
import pinocchio as pin

from stages.ik import box_obstacle, floor_obstacle, robot_shapes
from stages.stability import ContactPoint

# Outward unit normal of every surface (robot obstacle frame).
SURFACE_NORMALS = {"floor": (0.0, 0.0, 1.0), "obstacle_top": (0.0, 0.0, 1.0), "obstacle_front": (-1.0, 0.0, 0.0),
                   "obstacle_back": (1.0, 0.0, 0.0), "obstacle_left": (0.0, 1.0, 0.0),
                   "obstacle_right": (0.0, -1.0, 0.0)}
FLOOR, OBSTACLE = "floor", "obstacle"


def surface_normal(surface: str) -> np.ndarray:
    return np.array(SURFACE_NORMALS[surface])


def surface_body(surface: str) -> str:
    """The obstacle a surface belongs to: the floor or the box."""
    return FLOOR if surface == "floor" else OBSTACLE


@dataclass
class World:
    robot: object
    obstacle_size: tuple[float, float, float]
    obstacles: list = field(init=False)
    shapes: list = field(init=False)

    def __post_init__(self):
        depth, width, height = self.obstacle_size
        self.obstacles = [floor_obstacle(FLOOR, 0.0),
                          box_obstacle(OBSTACLE, (depth, width, height), (depth / 2, 0.0, height / 2))]
        self.shapes = robot_shapes(self.robot.shapes)
        self.shape_names = [s.name for s in self.shapes]
        self._limbs = {}
        self._local_points = {}

    @property
    def height(self) -> float:
        return float(self.obstacle_size[2])

    def touching_shape(self, link: str) -> str:
        return self.robot.contact_links[link].shape

    def contact_pairs(self, surfaces: dict[str, str]) -> list[tuple[str, str]]:
        """(touching shape, obstacle) of every link in contact: the pairs allowed to touch."""
        return [(self.touching_shape(link), surface_body(surface)) for link, surface in surfaces.items()]

    # -- limbs ---------------------------------------------------------------------------
    def limb_joints(self, link: str) -> set[int]:
        """Joint ids from the link's joint up to (without) the first joint with two or more child joints,
        and every joint below the link's (a foot hangs from a moving knee)."""
        if link not in self._limbs:
            model = self.robot.model
            children = {j: 0 for j in range(model.njoints)}
            for j in range(1, model.njoints):
                children[model.parents[j]] += 1
            own = model.frames[self.robot.contact_links[link].frame_id].parentJoint
            limb, joint = set(), own
            while joint > 0 and children[joint] < 2:
                limb.add(joint)
                joint = model.parents[joint]
            below = {own}
            for j in range(own + 1, model.njoints):  # a parent's id is smaller than its children's
                if model.parents[j] in below:
                    below.add(j)
            self._limbs[link] = limb | below
        return self._limbs[link]

    def limb_shapes(self, link: str) -> list[str]:
        joints = self.limb_joints(link)
        return [s.name for s in self.shapes if s.parent_joint in joints]

    # -- contact points ------------------------------------------------------------------
    def local_contact_points(self, link: str) -> np.ndarray:
        """Points (k x 3) in the link's contact frame where it pushes: sole corners, or the frame origin."""
        if link not in self._local_points:
            robot = self.robot
            contact = robot.contact_links[link]
            shape = robot.shape(contact.shape)
            points = np.zeros((1, 3))
            if isinstance(shape.geometry, fcl.Box):
                frame = robot.model.frames[contact.frame_id]
                # box corners in the contact frame; the face the frame lies on has the smallest |z|
                half = 0.5 * np.asarray(shape.size)
                corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
                in_joint = corners @ shape.placement.rotation.T + shape.placement.translation
                in_frame = (in_joint - frame.placement.translation) @ frame.placement.rotation
                face = in_frame[np.argsort(np.abs(in_frame[:, 2]))[:4]]
                face[:, 2] = 0.0
                points = face
            self._local_points[link] = points
        return self._local_points[link]

    def stability_contacts(self, data: pin.Data, surfaces: dict[str, str]) -> list[ContactPoint]:
        """The contact points of the links in ``surfaces`` at the configuration of ``data`` (after FK)."""
        contacts = []
        for link, surface in surfaces.items():
            contact = self.robot.contact_links[link]
            pose = data.oMf[contact.frame_id]
            joint = self.robot.model.frames[contact.frame_id].parentJoint
            normal = surface_normal(surface)
            for k, point in enumerate(self.local_contact_points(link)):
                contacts.append(ContactPoint(f"{link}:{k}", joint, pose.act(point), normal))
        return contacts
