"""Hierarchical QP inverse kinematics for a floating-base robot (Pinocchio model + FCL shapes).

Public API:

    Kinematics                      one configuration's kinematics, Jacobian helpers
    FrameTask, PointTask, RelativeFrameTask, RelativePointTask,
    NormalAlignmentTask, ComTask, PostureTask   tasks as (error, Jacobian)
    RobotShape, Obstacle, box_obstacle, CollisionModel   FCL distances and their gradients
    JointBounds, DamperSettings, Damper         constraints (bounds, G v <= h)
    HierarchicalIK                  the cascade of QPs over priority levels, `step` and `solve`
    DaqpQP, ClarabelQP              QP backends behind one interface
    settings_from_params            the `postures.ik` / `postures.collision` config as objects

The library knows nothing of COMAN or of the pipeline: it takes a pin.Model
and the shapes, so it can be tested on any robot.
"""

from stages.ik.collision import CollisionModel, Distances, Obstacle, RobotShape, box_obstacle, floor_obstacle, robot_shapes
from stages.ik.kinematics import Kinematics
from stages.ik.limits import Damper, DamperSettings, JointBounds
from stages.ik.qp import ClarabelQP, DaqpQP, QPResult, make_backend
from stages.ik.solver import HierarchicalIK, IKResult, StepResult
from stages.ik.tasks import (ComTask, FrameTask, NormalAlignmentTask, PointTask, PostureTask,
                             RelativeFrameTask, RelativePointTask, Task, frame_id)

__all__ = [
    "CollisionModel", "Distances", "Obstacle", "RobotShape", "box_obstacle", "floor_obstacle", "robot_shapes", "Kinematics",
    "Damper", "DamperSettings", "JointBounds", "ClarabelQP", "DaqpQP", "QPResult", "make_backend",
    "HierarchicalIK", "IKResult", "StepResult", "ComTask", "FrameTask", "NormalAlignmentTask",
    "PointTask", "PostureTask", "RelativeFrameTask", "RelativePointTask", "Task", "frame_id",
]
