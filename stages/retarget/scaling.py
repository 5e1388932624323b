"""From the human's scene to the robot's: contact references and base poses.

The human's obstacle frame and the robot's share their conventions (floor at
z = 0, near face x = 0, the box centred on y = 0, the demonstrator and COMAN
starting at negative x facing +x), but not their sizes.  The map:

- one body-size ratio ``scale`` = COMAN's hip height / the human's hip height
  (COMAN's from its own forward kinematics at q = 0, the human's as
  ``human_hip_height_ratio`` × the scene's body height);
- sideways (y), distances are measured from the human's pelvis at the middle
  of stage C0 and scaled, so COMAN starts in front of the middle of its
  obstacle whatever spot the human started from;
- forwards (x), a point on the obstacle keeps its scaled depth from the near
  face; a point on the floor (and the pelvis) keeps its scaled distance from
  the human's C0 pelvis, re-anchored at COMAN's start, ``start_distance`` in
  front of the near face;
- heights are not scaled but snapped onto the robot obstacle's surfaces: the
  floor at z = 0, the top at z = height, a point on a vertical face at the same
  fraction of the face's height; points are kept ``edge_margin_m`` inside the
  face they touch;
- normals are the robot surface's outward normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcplan.errors import StageError

SURFACE_NORMALS = {
    "floor": (0.0, 0.0, 1.0), "top": (0.0, 0.0, 1.0), "front": (-1.0, 0.0, 0.0),
    "back": (1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0),
}


@dataclass(frozen=True)
class SceneScaling:
    scale: float                  # robot / human body size (-)
    anchor_xy: tuple              # the human's pelvis at mid-C0, human obstacle frame (m)
    start_distance: float         # COMAN's pelvis in front of its obstacle's near face at C0 (m)
    human_size: tuple             # human obstacle depth, width, height (m)
    robot_size: tuple             # robot obstacle depth, width, height (m)
    edge_margin: float            # keep contact references this far inside their face (m)
    floor_gap: float              # a floor contact stays at least this far in front of the near face (m)

    def floor_x(self, x):
        return -self.start_distance + self.scale * (np.asarray(x) - self.anchor_xy[0])

    def side_y(self, y):
        return self.scale * (np.asarray(y) - self.anchor_xy[1])

    def base_position(self, p) -> np.ndarray:
        """Human pelvis positions (N, 3) -> COMAN base positions in the robot obstacle frame."""
        p = np.atleast_2d(p)
        return np.stack([self.floor_x(p[:, 0]), self.side_y(p[:, 1]), self.scale * p[:, 2]], axis=1)

    def contact_point(self, surface: str, point) -> tuple[np.ndarray, np.ndarray]:
        """One demonstrated contact point (human obstacle frame) -> (robot point, robot normal).

        ``surface``: floor, or an obstacle face (top, front, back, left, right; the
        contacts stage writes them as obstacle_top, ...)."""
        surface = surface.removeprefix("obstacle_")
        if surface not in SURFACE_NORMALS:
            raise StageError(f"unknown contact surface '{surface}' (known: {', '.join(SURFACE_NORMALS)})",
                             stage="retarget")
        x, y, z = (float(v) for v in point)
        depth, width, height = self.robot_size
        m = self.edge_margin
        half = 0.5 * width
        ry = float(np.clip(self.side_y(y), -half + m, half - m))
        rx = float(np.clip(self.scale * x, m, depth - m))
        face_z = float(np.clip(z / self.human_size[2] * height, m, height - m))
        if surface == "floor":
            return np.array([min(float(self.floor_x(x)), -self.floor_gap), float(self.side_y(y)), 0.0]), \
                np.array(SURFACE_NORMALS[surface])
        if surface == "top":
            target = (rx, ry, height)
        elif surface == "front":
            target = (0.0, ry, face_z)
        elif surface == "back":
            target = (depth, ry, face_z)
        else:
            target = (rx, half if surface == "left" else -half, face_z)
        return np.array(target), np.array(SURFACE_NORMALS[surface])


def human_hip_height(body_height: float, params: dict) -> float:
    return float(params["human_hip_height_ratio"]) * float(body_height)


def robot_hip_height(robot) -> float:
    """Height of COMAN's hip axes above its soles at q = 0 (legs straight)."""
    import pinocchio as pin
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    hips = [data.oMi[model.getJointId(n)].translation[2] for n in ("LHipSag", "RHipSag")]
    soles = [data.oMf[model.getFrameId(n)].translation[2] for n in ("l_sole", "r_sole")]
    return float(np.mean(hips) - np.mean(soles))
