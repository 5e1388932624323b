"""The three worlds of a demo and how they relate to the obstacle frame.

- Xsens: Z up, origin and heading where the MVN calibration left them; the
  true pose differs from the nominal one written to scene.yaml by a few
  centimetres and about a degree, as a user's measurement would.
- Motive (OptiTrack): Y up (obstacle z is Motive's Y, right-handed), the table
  somewhere on the capture floor, turned about the vertical.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def draw_xsens_transform(rng, p) -> dict:
    nominal = p["xsens_to_obstacle"]
    dxy = rng.uniform(-1.0, 1.0, 2) * p["xsens_error_m"]
    dyaw = rng.uniform(-1.0, 1.0) * p["xsens_error_deg"]
    t = np.array(nominal["translation"], float) + np.array([dxy[0], dxy[1], 0.0])
    return {"translation": t, "yaw_deg": float(nominal["yaw_deg"]) + float(dyaw)}


def xsens_rotation(T) -> np.ndarray:
    return Rotation.from_euler("z", T["yaw_deg"], degrees=True).as_matrix()


def draw_motive_transform(rng) -> dict:
    """Motive's world: Y up; the table somewhere on the capture floor, turned about the vertical."""
    return {"yaw_deg": float(rng.uniform(-40.0, 40.0)),
            "translation": np.array([rng.uniform(-1.5, 1.5), 0.0, rng.uniform(-1.5, 1.5)])}


def motive_transform_matrix(T):
    """(R, t) with p_motive = R p_obstacle + t (metres): obstacle z is Motive's Y (right-handed)."""
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])   # (x, y, z) -> (x, z, -y)
    R = Rotation.from_euler("y", T["yaw_deg"], degrees=True).as_matrix() @ base
    return R, np.asarray(T["translation"], float)
