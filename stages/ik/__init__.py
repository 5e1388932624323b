"""Hierarchical QP inverse kinematics for a floating-base robot (Pinocchio model + FCL shapes).

Public API:

    Kinematics                      one configuration's kinematics, Jacobian helpers
    FrameTask, PointTask, RelativeFrameTask, RelativePointTask,
    NormalAlignmentTask, ComTask, PostureTask   tasks as (error, Jacobian)
    RobotShape, Obstacle, box_obstacle, CollisionModel   FCL distances and their gradients
    Limit, Constraint               a limit's rows G v <= h (`compute_qp_inequalities(kin, dt)`)
    ConfigurationLimit, VelocityLimit           box limits (position limits with a gain, speeds)
    CollisionDamper, PairGroup, DamperSettings  velocity dampers on groups of shape pairs
      (self_collision, obstacle_avoidance, non_penetration, robot_damper build them)
    step, StepResult                the cascade of QPs over priority levels, one velocity
    level_rows, task_errors         a level's least-squares rows; the tasks' errors
    DaqpQP, ClarabelQP, FallbackQP  QP backends behind one interface (make_backend)

The library knows nothing of COMAN or of the pipeline: it takes a pin.Model
and the shapes, so it can be tested on any robot.  It keeps no iteration
state: the caller owns the loop.
"""

from stages.ik.collision import CollisionModel, Distances, Obstacle, RobotShape, box_obstacle, floor_obstacle, robot_shapes
from stages.ik.kinematics import Kinematics
from stages.ik.limits import (BoxLimit, CollisionDamper, ConfigurationLimit, Constraint, DamperSettings, Limit,
                              PairGroup, VelocityLimit, non_penetration, obstacle_avoidance, robot_damper,
                              self_collision)
from stages.ik.qp import ClarabelQP, DaqpQP, FallbackQP, QPResult, make_backend
from stages.ik.solver import StepResult, level_rows, step, task_errors
from stages.ik.tasks import (ComTask, FrameTask, HeadingTask, NormalAlignmentTask, PointTask, PostureTask,
                             RelativeFrameTask, RelativePointTask, Task, frame_id)

__all__ = [
    "CollisionModel", "Distances", "Obstacle", "RobotShape", "box_obstacle", "floor_obstacle", "robot_shapes", "Kinematics",
    "BoxLimit", "CollisionDamper", "ConfigurationLimit", "Constraint", "DamperSettings", "Limit", "PairGroup",
    "VelocityLimit", "non_penetration", "obstacle_avoidance", "robot_damper", "self_collision",
    "ClarabelQP", "DaqpQP", "FallbackQP", "QPResult", "make_backend",
    "StepResult", "level_rows", "step", "task_errors", "ComTask", "FrameTask", "HeadingTask", "NormalAlignmentTask",
    "PointTask", "PostureTask", "RelativeFrameTask", "RelativePointTask", "Task", "frame_id",
]
