"""One contact stage as a stack of priority levels, solved by the hierarchical IK of stages/ik.

For stage k with contact set Ck, support set Csup and reference link l in Csup
(all from the contacts stage):

- level 1: every support contact held where the stage before left it.  The
  reference link l is held in the world (6D for a foot, a 3D point
  otherwise); every other support is expressed relative to l (the contact
  task Ct = Ck - l):  a foot relative to a foot reference as a 6D relative
  pose, a point relative to a foot reference in the foot's frame, a point
  relative to a point reference as a world-axes offset (a point contact
  leaves the reference's orientation free, so its frame must not be used).
  A knee (postures.held_pose_links) is placed as a point and held as a point;
  in the stages after the one that placed it, a level of its own under the
  new contacts (and above the posture) keeps its shin's heading on the
  surface at the one it landed with (HeadingTask; sequence.with_held_poses):
  a shin lying along the table cannot swivel about the knee point without
  sliding the rest of it across the table.  It is a preference, not a hold:
  the levels above it (the new contacts, and the CoM when a stage lacking
  equilibrium raises it to level 2) turn the shin as far as they need.
- level 2: the new contacts of Ck (symmetric pairs together in the one
  level), relative to l in the same way, each weighted by its soft weight of
  the contacts stage's priority table (elbow 1.0, hand 0.1 on one chain);
  beside them the weak lift of a just released link (sequence.release_tasks)
  and, at C0, the pelvis placement.
- level 3: the posture task towards stage k's retargeted hint, beside a weak
  task keeping the CoM over the middle of the stage's contacts (horizontal
  rows, weight `stage_com_weight`): the hint alone may lean away from the supports.
  A posture found without static equilibrium is solved again with that CoM
  task raised into level 2 (beside the new contacts, under the supports).

Limits at every level (stages.ik): joint position limits, velocity limits,
and one damper: self-collision, obstacle/floor avoidance for every shape
except the touching shapes of Ck's links, which get the non-penetration row
instead (they may sink at most `contact_penetration`).

`solve_levels` iterates stages.ik.step with a trust region (no
coordinate moves more than `stage_max_step` per iteration) and its own stopping
rule: it stops as soon as every contact task is within a tenth of its
tolerance and the joint step has fallen below `stage_step_tolerance`, so a
slowly converging posture task does not spend the stage budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from stages.ik import (CollisionDamper, ComTask, ConfigurationLimit, DamperSettings, FrameTask, HeadingTask,
                       Kinematics,
                       PointTask, PostureTask, RelativeFrameTask, RelativePointTask, Task, VelocityLimit,
                       make_backend, robot_damper, step, task_errors)
from stages.ik.tasks import heading
from stages.postures.geometry import FEET, Surface, contact_pairs


@dataclass
class Target:
    """Where a contact link must be: its contact frame's origin (and, for a foot or a held knee, its rotation)."""

    link: str
    surface: Surface
    position: np.ndarray
    rotation: np.ndarray | None = None   # 3 x 3: feet, and supports of postures.held_pose_links once placed

    def pose(self) -> pin.SE3:
        return pin.SE3(np.eye(3) if self.rotation is None else self.rotation, np.asarray(self.position, float))

    @property
    def is_foot(self) -> bool:
        return self.link in FEET

    @property
    def held_heading(self) -> bool:
        """A point contact given a rotation (postures.held_pose_links once placed): held as a point, its touching
        shape's heading on the surface kept by a level of its own (held_heading_tasks)."""
        return not self.is_foot and self.rotation is not None


def touching_axis(robot, link: str) -> np.ndarray:
    """The axis of a contact link's touching capsule in its contact frame's coordinates (a shin's length)."""
    contact = robot.contact_links[link]
    frame = robot.model.frames[contact.frame_id]
    shape = robot.shape(contact.shape)
    if frame.parentJoint != shape.parent_joint:
        raise ValueError(f"{link}: contact frame and touching shape {contact.shape} are on different bodies")
    return frame.placement.rotation.T @ shape.placement.rotation[:, 2]


@dataclass
class PointOffsetTask(Task):
    """Point of a frame minus the origin of a reference frame, world axes: e = (p - o_ref) - d*."""

    frame_id: int = 0
    reference_id: int = 0
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def error_and_jacobian(self, kin):
        model = kin.model
        point = kin.frame_pose(self.frame_id).translation
        origin = kin.frame_pose(self.reference_id).translation
        jac = (kin.point_jacobian(model.frames[self.frame_id].parentJoint, point)
               - kin.point_jacobian(model.frames[self.reference_id].parentJoint, origin))
        return point - origin - self.target, jac


def world_task(robot, target: Target, gain: float, weight: float = 1.0) -> Task:
    frame = robot.contact_links[target.link].frame_id
    if target.is_foot:
        return FrameTask(target.link, gain, weight, frame_id=frame, target=target.pose())
    return PointTask(target.link, gain, weight, frame_id=frame, target=np.asarray(target.position, float))


def relative_task(robot, target: Target, reference: Target, gain: float, weight: float = 1.0) -> Task:
    """The contact task of `target` relative to the reference link's (held) target."""
    frame = robot.contact_links[target.link].frame_id
    ref_frame = robot.contact_links[reference.link].frame_id
    if reference.is_foot:
        ref_pose = reference.pose()
        if target.is_foot:
            return RelativeFrameTask(target.link, gain, weight, frame_id=frame, reference_id=ref_frame,
                                     target=ref_pose.actInv(target.pose()))
        return RelativePointTask(target.link, gain, weight, frame_id=frame, reference_id=ref_frame,
                                 target=ref_pose.actInv(np.asarray(target.position, float)))
    if target.is_foot:  # a sole's orientation cannot be relative to a point contact: keep it in the world
        return world_task(robot, target, gain, weight)
    return PointOffsetTask(target.link, gain, weight, frame_id=frame, reference_id=ref_frame,
                           target=np.asarray(target.position, float) - np.asarray(reference.position, float))


def contact_error(robot, data, target: Target) -> float:
    """Distance of the link's contact frame origin from its target (m), from forward kinematics."""
    achieved = data.oMf[robot.contact_links[target.link].frame_id].translation
    return float(np.linalg.norm(achieved - target.position))


def orientation_error(robot, data, target: Target) -> float:
    """Angle between a foot's sole frame and its target rotation (rad); for a held knee the angle its shin turned
    about the surface normal; 0 for other point contacts."""
    if target.rotation is None:
        return 0.0
    rotation = data.oMf[robot.contact_links[target.link].frame_id].rotation
    if target.held_heading:
        axis, normal = touching_axis(robot, target.link), np.asarray(target.surface.normal, float)
        now, wanted = heading(rotation @ axis, normal), heading(target.rotation @ axis, normal)
        return float(np.arctan2(normal @ np.cross(wanted, now), wanted @ now)) if now.any() and wanted.any() else 0.0
    return float(np.linalg.norm(pin.log3(target.rotation.T @ rotation)))


@dataclass
class ContactStageProblem:
    """Everything one stage solve needs besides its start configuration."""

    stage: int
    reference: str | None
    supports: dict[str, Target]          # held at level 1
    new: dict[str, Target]               # placed at level 2
    weights: dict[str, float]            # soft weight of each new contact
    q_hint: np.ndarray
    extra_level2: list[Task] = field(default_factory=list)   # e.g. C0's pelvis placement
    com_level: int = 3                   # 2: the CoM task beside the new contacts (a posture lacking equilibrium)
    com_target: np.ndarray | None = None # horizontal CoM target (x, y); None: the middle of the stage's contacts
                                         # (set: weighted `stage_release_com_weight` beside the posture)

    @property
    def targets(self) -> dict[str, Target]:
        return {**self.supports, **self.new}

    def with_new(self, new: dict[str, Target]) -> "ContactStageProblem":
        return ContactStageProblem(self.stage, self.reference, self.supports, new, self.weights, self.q_hint,
                                   self.extra_level2, self.com_level, self.com_target)

    def with_com_level(self, level: int) -> "ContactStageProblem":
        return ContactStageProblem(self.stage, self.reference, self.supports, self.new, self.weights, self.q_hint,
                                   self.extra_level2, level, self.com_target)

    def with_com_target(self, target) -> "ContactStageProblem":
        """The same stage with the CoM task pulling towards a given horizontal point, beside the posture with
        the weight `stage_release_com_weight`: the contacts stay exact, the posture keeps the free limbs
        near the hint (a CoM level of its own swings a hanging foot to move the CoM)."""
        return ContactStageProblem(self.stage, self.reference, self.supports, self.new, self.weights, self.q_hint,
                                   self.extra_level2, self.com_level, np.asarray(target, float)[:2].copy())


def build_levels(robot, problem: ContactStageProblem, ik_params: dict) -> list[list[Task]]:
    gain = float(ik_params["task_gain"])
    reference = problem.supports.get(problem.reference)
    level1, level2 = [], list(problem.extra_level2)
    if reference is None:  # no support: every contact in the world frame (only a degenerate first stage)
        level1 = [world_task(robot, t, gain) for t in problem.supports.values()]
        level2 += [world_task(robot, t, gain, problem.weights.get(l, 1.0)) for l, t in problem.new.items()]
    else:
        level1 = [world_task(robot, reference, gain)]
        level1 += [relative_task(robot, t, reference, gain) for l, t in problem.supports.items()
                   if l != problem.reference]
        level2 += [relative_task(robot, t, reference, gain, problem.weights.get(l, 1.0))
                   for l, t in problem.new.items()]
    posture = PostureTask("posture", float(ik_params["posture_gain"]), 1.0, q_hint=problem.q_hint)
    com = com_task(problem, ik_params)
    headings = held_heading_tasks(robot, problem, gain)
    if problem.com_target is not None:
        levels = [level1, level2, [posture, com]]
    elif problem.com_level == 2:
        levels = [level1, level2 + [com], [posture]]
    else:
        levels = [level1, level2, [posture, com]]
    return levels[:2] + [headings] + levels[2:] if headings else levels


def held_heading_tasks(robot, problem: ContactStageProblem, gain: float) -> list[Task]:
    """A level of its own under the new contacts (and above the posture): every held knee's shin keeps the
    heading on its surface it landed with (Target.held_heading; sequence.with_held_poses), so the posture hint
    cannot turn a loaded shin about its knee point; the levels above may (on the sample climbs C7's CoM, raised to
    level 2 for equilibrium, turns the left shin 24 degrees; placing C8's right knee turns it 71 degrees)."""
    tasks = []
    for link, target in problem.supports.items():
        if target.held_heading:
            axis = touching_axis(robot, link)
            tasks.append(HeadingTask(f"heading {link}", gain, 1.0, frame_id=robot.contact_links[link].frame_id,
                                     axis=axis, normal=np.asarray(target.surface.normal, float),
                                     target_heading=np.asarray(target.rotation, float) @ axis))
    return tasks


def com_task(problem: ContactStageProblem, ik_params: dict) -> ComTask:
    """Level 3 beside the posture: the CoM over the middle of the stage's contacts (horizontal rows only),
    so that a stage whose hint leans away from its supports still finds a static equilibrium."""
    if problem.com_target is not None:
        target = np.array([*problem.com_target, 0.0])
    else:
        points = np.array([t.position for t in problem.targets.values()])
        target = np.array([*points[:, :2].mean(axis=0), 0.0])
    scale = ik_params["stage_com_weight"] if problem.com_target is None else ik_params["stage_release_com_weight"]
    weight = float(scale) * np.array([1.0, 1.0, 0.0])
    return ComTask("com", float(ik_params["posture_gain"]), weight, target=target)


def adjacent_pairs(robot, collision, touching: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """(shape, obstacle) pairs of the shapes on a touching shape's body or on its parent body."""
    model = robot.model
    near = set()
    for shape_name, obstacle in touching:
        joint = robot.shape(shape_name).parent_joint
        bodies = {joint, model.parents[joint]}
        near |= {(s.name, obstacle) for s in robot.shapes if s.parent_joint in bodies and s.name != shape_name}
    touching_set = set(touching)
    return sorted(p for p in near if p in set(collision.obstacle_pairs) and p not in touching_set)


def make_damper(robot, collision, problem: ContactStageProblem, collision_params: dict,
                adjacent_safety: float | None = None) -> CollisionDamper:
    """The stage's damper.  The shapes next to a touching shape keep `adjacent_safety` from the obstacles
    (default the obstacle safety distance): with a forearm flat on the table and the elbow at its flexion
    limit, the upper arm passes a few millimetres above the table's surface, and a shin on a knee contact
    does the same with the thigh; holding them at the full delta_s is only possible by lifting the held
    contacts (the dampers are hard constraints, the supports a task)."""
    self_settings = DamperSettings(float(collision_params["self_influence_distance"]),
                                   float(collision_params["self_safety_distance"]),
                                   float(collision_params["self_gain"]))
    obstacle_settings = DamperSettings(float(collision_params["obstacle_influence_distance"]),
                                       float(collision_params["obstacle_safety_distance"]),
                                       float(collision_params["obstacle_gain"]))
    extra = {"contact_gain": float(collision_params["contact_gain"])} if "contact_gain" in collision_params else {}
    touching = touching_pairs(robot, problem)
    damper = robot_damper(collision, self_settings, obstacle_settings, contact_pairs=touching,
                          allowed_penetration=float(collision_params["contact_penetration"]), **extra)
    damper.set_safety_distance(adjacent_pairs(robot, collision, touching),
                               obstacle_settings.safety_distance if adjacent_safety is None else adjacent_safety)
    return damper


def touching_pairs(robot, problem: ContactStageProblem) -> list[tuple[str, str]]:
    """(touching shape, surface) of every contact of the stage."""
    return contact_pairs(robot, {link: t.surface for link, t in problem.targets.items()})


@dataclass
class LevelSolution:
    q: np.ndarray
    iterations: int
    converged: bool
    status: str
    level_residuals: list[float]
    task_errors: dict[str, float]


def solve_levels(robot, collision, problem: ContactStageProblem, q_start: np.ndarray, params: dict,
                 max_iterations: int | None = None, with_posture: bool = True) -> LevelSolution:
    """Iterate the cascade from q_start until the contacts are reached and the step is small."""
    ik_params = params["ik"]
    model = robot.model
    levels = build_levels(robot, problem, dict(ik_params, stage_com_weight=params["stage_com_weight"],
                                               stage_release_com_weight=params["stage_release_com_weight"]))
    if not with_posture:
        levels[-1] = []
    joints = ConfigurationLimit(model)
    limits = [joints, VelocityLimit(model, base_velocity_limit=float(ik_params["base_velocity_limit"])),
              make_damper(robot, collision, problem, params["collision"],
                          float(params["stage_adjacent_safety_distance_m"]))]
    dt, damping = float(ik_params["dt"]), float(ik_params["damping"])
    solver = make_backend(str(ik_params["backend"]))
    kin = Kinematics(model)
    tolerances = params["tolerances"]
    close_enough = 0.1 * min(float(tolerances["support_m"]), float(tolerances["new_contact_m"]))
    step_tolerance = float(params["stage_step_tolerance"])
    max_step = float(params["stage_max_step"])
    cap = int(max_iterations or params["stage_max_iterations"])
    contact_tasks = [t for t in levels[0] + levels[1][len(problem.extra_level2):] if t.name != "com"]
    q = np.array(q_start, float)
    result, converged, iterations = None, False, 0
    for iterations in range(1, cap + 1):
        result = step(kin.update(q), levels, limits, dt, damping, solver,
                      result is not None and result.first_level_exact)
        if result.failed_level == 0:
            break
        largest = np.max(np.abs(result.v)) * dt
        # a trust region: a long step leaves the held contacts by its second-order error (a 0.1 rad turn of
        # the base moves a foot 0.5 m away by 2.5 mm), so long steps are shortened, direction kept
        scale = min(1.0, max_step / largest) if largest > 0 else 1.0
        q = joints.clip(pin.integrate(model, q, result.v * dt * scale))
        if largest < step_tolerance:
            kin.update(q)
            if all(np.linalg.norm(t.error(kin)[:3]) < close_enough for t in contact_tasks):
                converged = True
                break
    status = "converged" if converged else ("qp_failed" if result is not None and result.failed_level == 0
                                            else "max_iterations")
    return LevelSolution(q, iterations, converged, status, result.level_residuals if result else [],
                         task_errors(kin.update(q), levels))
