"""IK tracking of one phase: supports held by the hard level, dampers active, targets moved node by node.

Priority levels of every phase (the IK library's cascade of QPs):

    1. the support contacts, held where they are (feet 6D, other links 3D)
    2. the horizontal centre of mass (shift: moved to the transition CoM; lift,
       move, place: held there, so the posture stays statically stable on Csup)
    3. the moving link's contact point along its path (a moving sole: its whole pose,
       orientation rows weighted by rotation_weight), and any lifted link kept where it was lifted
    4. the moving point contact's frame z axis turning towards its stage-posture direction
       (rotation_weight; in "place" it joins level 3: the orientation decides where the
       touching shape lands), and the posture task towards the phase's reference posture

Constraints at every level: joint position and velocity limits, self-collision
dampers, obstacle dampers for every shape (the shapes next to a touching shape
with the postures stage's smaller safety distance), the non-penetration rows of the
touching shapes of active contacts, and in the "move" phase a second obstacle
damper that keeps the moving limb `clearance_m` (+ buffer) clear.  Each is a
limit of the IK library (stages.ik.limits), all applied in every level.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from mcplan.errors import StageError
from models.layout import joint_q_slice
from stages.ik import (CollisionDamper, CollisionModel, ComTask, ConfigurationLimit, DamperSettings, FrameTask,
                       Kinematics, Limit, NormalAlignmentTask, PointTask, PostureTask, Task, VelocityLimit,
                       make_backend, robot_damper, step)


@dataclass
class MovingPoint:
    """The tasks of a moving point contact: position (level 3), frame z axis (level 4)."""

    position: PointTask
    turn: NormalAlignmentTask

    def set_target(self, pose: pin.SE3) -> None:
        self.position.target = pose.translation.copy()
        self.turn.target_direction = pose.rotation[:, 2].copy()


@dataclass
class PhaseSpec:
    """What one phase holds, moves and may touch."""

    name: str
    transition: str                        # e.g. "C2->C3", for error messages
    supports: dict[str, pin.SE3]           # link -> held contact-frame pose (world)
    touching: dict[str, str]               # link -> surface its touching shape may touch (supports, placed link)
    moving: dict[str, pin.SE3] = field(default_factory=dict)   # link -> initial target (updated by the path)
    margin_links: tuple[str, ...] = ()     # limbs kept clearance_m clear (move phase)
    com_target: np.ndarray | None = None   # horizontal CoM target (x, y), None: no CoM task
    posture: np.ndarray | None = None      # reference posture (q)
    end: np.ndarray | None = None          # the posture the phase must reach exactly (converge), None: free end


@dataclass
class PhaseIK:
    """One phase's IK: its levels and limits, and the state the tracker carries from step to step."""

    levels: list[list[Task]]
    joints: ConfigurationLimit            # the phase's joint range (clips the QP's overshoot)
    dampers: list[CollisionDamper]        # the collision limits, in the order their rows are stacked
    speeds: VelocityLimit
    kin: Kinematics
    first_level_exact: bool = False       # stages.ik.step's shortcut, carried to the next step

    @property
    def limits(self) -> list[Limit]:
        return [self.joints, self.speeds, *self.dampers]


class Tracker:
    """Builds the IK of a phase and runs it along the phase's targets."""

    def __init__(self, world, params: dict, postures_params: dict):
        self.world = world
        self.robot = world.robot
        self.model = world.robot.model
        self.params = params
        ik, col = postures_params["ik"], postures_params["collision"]
        self.ik_params = ik
        self.dt = float(ik["dt"])
        self.task_gain = float(ik["task_gain"])
        self.posture_gain = float(ik["posture_gain"])
        speed = np.minimum(np.asarray(self.model.velocityLimit, float), float(params["ik_joint_speed_rps"]))
        self.speeds = VelocityLimit(self.model, speed, base_velocity_limit=float(params["ik_base_speed"]))
        buffer = float(params["damper_buffer_m"])
        self.self_settings = DamperSettings(float(col["self_influence_distance"]),
                                            float(col["self_safety_distance"]) + float(params["self_buffer_m"]),
                                            float(col["self_gain"]))
        self.obstacle_settings = DamperSettings(float(col["obstacle_influence_distance"]),
                                                float(col["obstacle_safety_distance"]) + buffer,
                                                float(col["obstacle_gain"]))
        self.adjacent_settings = DamperSettings(float(col["obstacle_influence_distance"]),
                                                float(postures_params.get("stage_adjacent_safety_distance_m",
                                                                          col["obstacle_safety_distance"])),
                                                float(col["obstacle_gain"]))
        margin = float(params["clearance_m"]) + float(params["clearance_buffer_m"])
        self.margin_settings = DamperSettings(margin + float(col["obstacle_influence_distance"]), margin,
                                              float(col["obstacle_gain"]))
        free = float(params["free_clearance_m"])
        self.free_settings = DamperSettings(free + float(col["obstacle_influence_distance"]), free,
                                            float(col["obstacle_gain"]))
        self.free_links: tuple[str, ...] = ()  # set per transition by its planner (phases.py)
        self.penetration = float(col["contact_penetration"])
        self.contact_gain = float(col["contact_gain"])
        self.self_safety = float(col["self_safety_distance"])
        self.solver = make_backend(str(ik["backend"]), fallback="clarabel")
        self.probe = Kinematics(self.model)  # the kinematics of a trial step (Tracker.step)

    def joint_limits(self, q_start: np.ndarray | None) -> ConfigurationLimit:
        """Joint limits limit_margin_rad inside the model's (so the timing spline cannot overshoot them), but
        never tighter than the phase's start: a stage posture at a limit is not moved off it.  A joint covers
        only `limit_gain` of its remaining range per step: it slows down exponentially towards a limit instead
        of stopping in one step, so the tracked path has no kink there (a kink would make the timing spline
        bend sharply)."""
        margin = float(self.params["limit_margin_rad"])
        lower, upper = self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()
        joints = joint_q_slice(self.model)
        lower[joints] += margin
        upper[joints] -= margin
        if q_start is not None:
            lower[joints] = np.minimum(lower[joints], q_start[joints])
            upper[joints] = np.maximum(upper[joints], q_start[joints])
        return ConfigurationLimit(self.model, lower, upper, gain=float(self.params["limit_gain"]))

    # -- building ----------------------------------------------------------------------------
    def adjacent_pairs(self, touching: list[tuple[str, str]]) -> set[tuple[str, str]]:
        """(shape, obstacle) of the shapes on a touching shape's body or its parent body (the upper arm over a
        forearm on the table, the thigh over a knee): the stage postures keep them only
        postures.stage_adjacent_safety_distance_m from that obstacle, so their damper does too."""
        model = self.model
        near = set()
        for shape, obstacle in touching:
            joint = self.robot.shape(shape).parent_joint
            bodies = {joint, model.parents[joint]}
            near |= {(s.name, obstacle) for s in self.robot.shapes if s.parent_joint in bodies and s.name != shape}
        return near - set(touching)

    def free_limbs(self, spec: PhaseSpec) -> set[str]:
        """The shapes of the whole limbs of ``free_links`` (out of contact before and after the transition)
        that share no joint with a limb touching or moving in this phase: a released foot hanging while the
        body shifts, not one below a knee in contact."""
        engaged = {s for link in set(spec.touching) | set(spec.moving) for s in self.world.limb_shapes(link)}
        limbs = [set(self.world.limb_shapes(link)) for link in self.free_links]
        return set().union(*[limb for limb in limbs if not limb & engaged])

    def dampers(self, spec: PhaseSpec) -> tuple[list[CollisionDamper], CollisionDamper | None]:
        """The phase's collision limits, and among them the moving limb's clearance damper (None: none)."""
        world = self.world
        names = [o.name for o in world.obstacles]
        margin_shapes = {s for link in spec.margin_links for s in world.limb_shapes(link)}
        margin_shapes -= {world.touching_shape(link) for link in spec.touching}
        touching = world.contact_pairs(spec.touching)
        free = self.free_limbs(spec) - margin_shapes
        own = margin_shapes | free  # shapes with a damper of their own
        adjacent = {p for p in self.adjacent_pairs(touching) if p[0] not in own}
        others = [(s.name, o) for s in world.shapes if s.name not in own for o in names
                  if (s.name, o) not in adjacent]
        main = CollisionModel(world.shapes, world.obstacles, self.robot.self_collision_pairs, others)
        dampers = [robot_damper(main, self.self_settings, self.obstacle_settings, contact_pairs=touching,
                                allowed_penetration=self.penetration, contact_gain=self.contact_gain)]
        if adjacent:
            near = CollisionModel(world.shapes, world.obstacles, [], sorted(adjacent))
            dampers.append(robot_damper(near, self.self_settings, self.adjacent_settings, check_self=False))
        if free:
            limbs = CollisionModel(world.shapes, world.obstacles, [], [(s, o) for s in sorted(free) for o in names])
            damper = robot_damper(limbs, self.self_settings, self.free_settings, check_self=False)
            if spec.end is not None:  # a phase ending at a posture whose free limb sits closer must reach it
                damper.relax_to(Kinematics(self.model).update(spec.end),
                                {"obstacle": float(self.params["relax_headroom_m"])})
            dampers.append(damper)
        margin = None
        if margin_shapes:
            limb = CollisionModel(world.shapes, world.obstacles, [],
                                  [(s, o) for s in sorted(margin_shapes) for o in names])
            margin = robot_damper(limb, self.self_settings, self.margin_settings, check_self=False)
            dampers.append(margin)
        return dampers, margin

    def is_sole(self, link: str) -> bool:
        return len(self.world.local_contact_points(link)) > 1

    def support_task(self, link: str, pose: pin.SE3):
        contact = self.robot.contact_links[link]
        # the support gain removes the whole error each step: what a long step leaves (second order in the
        # step) is corrected at once instead of piling up to twice its size at gain 0.5
        gain = float(self.params["support_gain"])
        if self.is_sole(link):  # a sole: flat on its surface
            return FrameTask(f"support {link}", gain=gain, frame_id=contact.frame_id, target=pose.copy())
        return PointTask(f"support {link}", gain=gain, frame_id=contact.frame_id,
                         target=pose.translation.copy())

    def moving_task(self, link: str, pose: pin.SE3) -> FrameTask:
        """A moving sole: its whole pose (orientation rows weighted by rotation_weight)."""
        w = float(self.params["rotation_weight"])
        return FrameTask(f"move {link}", gain=self.task_gain, weight=np.array([1, 1, 1, w, w, w], float),
                         frame_id=self.robot.contact_links[link].frame_id, target=pose.copy())

    def moving_point(self, link: str, pose: pin.SE3) -> "MovingPoint":
        """A moving hand, elbow or knee: its contact point, and (one level lower) its frame's z axis."""
        frame = self.robot.contact_links[link].frame_id
        return MovingPoint(PointTask(f"move {link}", gain=self.task_gain, frame_id=frame,
                                     target=pose.translation.copy()),
                           NormalAlignmentTask(f"turn {link}", gain=self.task_gain,
                                               weight=float(self.params["rotation_weight"]), frame_id=frame,
                                               target_direction=pose.rotation[:, 2].copy()))

    def build(self, spec: PhaseSpec, q_start: np.ndarray | None = None) -> tuple[PhaseIK, dict]:
        moving = {l: (self.moving_task(l, p) if self.is_sole(l) else self.moving_point(l, p))
                  for l, p in spec.moving.items()}
        tasks = {"supports": [self.support_task(l, p) for l, p in spec.supports.items()], "moving": moving}
        levels = [tasks["supports"]]
        if spec.com_target is not None:
            tasks["com"] = ComTask("com", gain=self.task_gain, weight=np.array([1.0, 1.0, 0.0]),
                                   target=np.array([*spec.com_target, 0.0]))
            levels.append([tasks["com"]])
        points = [m for m in moving.values() if isinstance(m, MovingPoint)]
        level = [m.position if isinstance(m, MovingPoint) else m for m in moving.values()]
        if spec.name == "place":  # touching down: the link's orientation decides where its shape lands
            levels.append(level + [m.turn for m in points])
            lowest = []
        else:
            levels.append(level)
            lowest = [m.turn for m in points]
        if spec.posture is not None:
            tasks["posture"] = PostureTask("posture", gain=self.posture_gain,
                                           weight=float(self.params["posture_weight"]), q_hint=spec.posture.copy())
            lowest.append(tasks["posture"])
        levels.append(lowest)
        dampers, margin = self.dampers(spec)
        if q_start is not None:
            # A stage posture may sit inside a damper's safety distance (the postures stage checks with its own
            # slack): a damper demanding all of it would push the held supports off their contacts, one holding
            # a pair exactly at its checked distance would let it dip below as the motion slides along it (the
            # rows are first order).  So such pairs keep their start distance, down to checked + headroom.
            headroom = float(self.params["relax_headroom_m"])
            kin = Kinematics(self.model).update(q_start)
            for damper in dampers:
                if damper is not margin:
                    damper.relax_to(kin, {"self": self.self_safety + headroom, "obstacle": headroom})
            if margin is not None:  # a limb starting inside the checked clearance is pushed out to it
                margin.relax_to(kin, {"obstacle": float(self.params["clearance_m"]) + headroom})
        ik = PhaseIK([lvl for lvl in levels if lvl], self.joint_limits(q_start), dampers, self.speeds,
                     Kinematics(self.model))
        return ik, tasks

    # -- running -----------------------------------------------------------------------------
    def step(self, ik: PhaseIK, q: np.ndarray, spec: PhaseSpec) -> tuple[np.ndarray, float]:
        """One IK step, shortened (halved, at most `step_halvings` times) while it brings a damped pair more
        than `linearisation_tolerance_m` closer than its rows allow: the rows are first order, and a
        long step that turns a box about its nearest point, or crosses an obstacle edge where the nearest
        feature changes, can otherwise sink a shape into the obstacle within one step."""
        result = step(ik.kin.update(q), ik.levels, ik.limits, self.dt, float(self.params["ik_damping"]),
                      self.solver, ik.first_level_exact)
        if result.failed_level == 0:
            raise StageError(f"transition {spec.transition}, phase {spec.name}: the supports cannot be held "
                             f"under the collision constraints ({result.status})", stage="transitions")
        ik.first_level_exact = result.first_level_exact
        v = result.v
        floors = [d.guaranteed(d.pair_minimum(ik.kin)) for d in ik.dampers]
        tolerance = float(self.params["linearisation_tolerance_m"])
        halvings = int(self.params["step_halvings"])
        for halving in range(halvings + 1):
            q_next = ik.joints.clip(pin.integrate(self.model, q, v * self.dt))
            if halving == halvings:
                break
            self.probe.update(q_next)
            if all(np.all(d.pair_minimum(self.probe) >= f - tolerance) for d, f in zip(ik.dampers, floors)):
                break
            v = 0.5 * v
        return q_next, float(np.max(np.abs(v)) * self.dt)

    def track(self, spec: PhaseSpec, q: np.ndarray, n_nodes: int, update) -> tuple[list[np.ndarray], dict]:
        """Run the phase: ``update(tasks, s)`` moves the targets to path parameter s in (0, 1].

        Returns the configurations after each node (the first is q) and the tasks.
        """
        ik, tasks = self.build(spec, q)
        nodes = [q.copy()]
        iterations = int(self.params["node_iterations"])
        spacing = float(self.params["node_spacing_rad"])

        def keep_if_far(q):
            # a fast stretch keeps a node every node_spacing_rad: the spline between nodes leaves the IK's
            # (support-holding, collision-free) configurations by about the square of the spacing
            if np.max(np.abs(pin.difference(self.model, nodes[-1], q))) > spacing:
                nodes.append(q.copy())

        for k in range(1, n_nodes + 1):
            update(tasks, k / n_nodes)
            for i in range(iterations):
                q, _ = self.step(ik, q, spec)
                if i < iterations - 1:
                    keep_if_far(q)
            nodes.append(q.copy())
        # converge on the final targets, keeping a node every `iterations` steps (or sooner, as above)
        tolerance = float(self.ik_params["step_tolerance"])
        for count in range(1, int(self.params["final_iterations"]) + 1):
            q, step = self.step(ik, q, spec)
            if step < tolerance:
                break
            if count % iterations == 0:
                nodes.append(q.copy())
            else:
                keep_if_far(q)
        nodes.append(q.copy())
        return nodes, tasks
