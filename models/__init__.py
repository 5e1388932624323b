"""The COMAN model: one URDF, read by Pinocchio, FCL and MuJoCo.

    from models import load_robot, build_mujoco_scene
"""

from models.robot import CollisionShape, ContactLink, PairDistance, Robot, load_robot, model_params
from models.mujoco_scene import MujocoScene, build_mujoco_scene

__all__ = ["CollisionShape", "ContactLink", "PairDistance", "Robot", "load_robot", "model_params",
           "MujocoScene", "build_mujoco_scene"]
