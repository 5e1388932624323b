"""Play a plan on COMAN in MuJoCo and log what happens.

1. Settle: the plan's first posture is placed in the scene, lifted out of any
   penetration to ``settle_clearance_m`` above contact, then dropped: the
   servos hold that posture for ``settle_time_s`` while gravity brings the
   robot onto its supports. The log's time 0 is the end of settling.
2. Play: at every physics step the servo targets are the plan's joint angles
   interpolated linearly at that instant, plus the contact press (press.py:
   the active hand, elbow and knee contacts pressed into their surfaces until
   each carries validate.press_force_n), updated every 1 / press_rate_hz from
   the forces measured and ramped linearly in between.
3. Hold: the servos hold the final posture for ``final_hold_s``.

Every ``1 / log_rate_hz`` the log records the base pose, joints, servo
torques, contact frames (MuJoCo sites), the normal force of every contact
between a robot shape and the floor or an obstacle face (the face whose normal
is closest to the contact's push) and each shape's sliding velocity there; every
``1 / mcap_rate_hz`` it also keeps body poses and contact points for sim.mcap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np

from mcplan.errors import ConfigError
from mcplan.progress import Progress
from models.mujoco_scene import FREE_JOINT
from schemas import LINKS
from schemas.transitions import SURFACES
from stages.ik.kinematics import cross_rows
from stages.validate.criteria import SURFACE_NORMALS
from stages.validate.plan import Plan
from stages.validate.press import ContactPress

FLOOR = SURFACES.index("floor")


class ContactSample(NamedTuple):
    force: np.ndarray       # (S, F) normal force per robot shape and surface, N
    deepest: float          # deepest robot-environment penetration, m
    centres: list           # [(centre of pressure, push direction, force)] per touching shape and surface
    slide: np.ndarray       # (S, 3) force-weighted sliding velocity at each shape's contacts, m/s


@dataclass
class SimLog:
    """Arrays of the logged samples (N): see stages/validate/criteria.py for their layout."""
    time_s: np.ndarray
    final_hold: np.ndarray          # (N,) bool
    base_pos: np.ndarray            # (N, 3)
    base_quat: np.ndarray           # (N, 4) w,x,y,z
    joints: np.ndarray              # (N, J) rad, plan.joint_names order
    torque: np.ndarray              # (N, J) servo torque, Nm
    frame_pos: np.ndarray           # (N, L, 3) contact frames
    shape_force: np.ndarray         # (N, S, F) normal force per robot shape and surface, N
    penetration: np.ndarray         # (N,) m
    slide_velocity: np.ndarray      # (N, S, 3) m/s, force-weighted sliding velocity at each shape's contacts
    shape_names: list[str]          # robot shapes, models' Robot.shapes order
    body_names: list[str]           # MuJoCo bodies of the robot, for sim.mcap
    settle: dict
    frames: list = field(default_factory=list)  # sim.mcap samples: (t, body poses, contacts, joints, velocities)


class ContactReader:
    """Sorts MuJoCo's contacts into (robot shape, surface, normal force, penetration), vectorised.

    The normal force of a contact is what mj_contactForce reports, read straight from the
    constraint forces: the first row for elliptic cones, the sum of the 2 (dim - 1) pyramid
    edges for pyramidal ones.
    """

    OBSTACLE_FACES = ("obstacle_top", "obstacle_front", "obstacle_back", "obstacle_left", "obstacle_right")

    def __init__(self, scene, obstacle_size):
        model = scene.model
        self.model, self.data = model, scene.data
        self.shape_names = [s.name for s in scene.robot.shapes]
        self.shape_of_geom = np.full(model.ngeom, -1)
        for i, name in enumerate(self.shape_names):
            self.shape_of_geom[scene.geom_index[name]] = i
        self.floor = model.geom("floor").id
        self.obstacle = model.geom("obstacle").id if obstacle_size is not None else -1
        self.is_env = np.zeros(model.ngeom, bool)
        self.is_env[[g for g in (self.floor, self.obstacle) if g >= 0]] = True
        self.face_index = np.array([SURFACES.index(f) for f in self.OBSTACLE_FACES])
        self.elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC

    def obstacle_faces(self, push: np.ndarray) -> np.ndarray:
        """Surface index of the obstacle face whose outward normal is closest to each contact's push on the
        robot (n, 3): a shape resting on an edge is judged by the direction it is pushed, which its
        position (on both faces at once) cannot tell."""
        return self.face_index[np.argmax(push @ SURFACE_NORMALS[self.face_index].T, axis=1)]

    def normal_forces(self, address: np.ndarray, dim: np.ndarray) -> np.ndarray:
        efc = self.data.efc_force
        if self.elliptic:
            rows = np.ones_like(dim)
        else:
            rows = np.where(dim > 1, 2 * (dim - 1), 1)
        total = np.concatenate([[0.0], np.cumsum(efc)])
        valid = address >= 0
        out = np.zeros(len(address))
        out[valid] = total[address[valid] + rows[valid]] - total[address[valid]]
        return out

    def read(self, with_points: bool = False, with_slide: bool = False) -> ContactSample:
        """The robot-environment contacts now: force per shape and surface, the deepest penetration, and on
        request the centres of pressure and the sliding velocity per shape."""
        data = self.data
        force = np.zeros((len(self.shape_names), len(SURFACES)))
        slide = np.zeros((len(self.shape_names), 3))
        n = data.ncon
        geom = data.contact.geom[:n]
        shape_a, shape_b = self.shape_of_geom[geom[:, 0]], self.shape_of_geom[geom[:, 1]]
        robot_first = (shape_a >= 0) & self.is_env[geom[:, 1]]
        robot_second = (shape_b >= 0) & self.is_env[geom[:, 0]]
        keep = robot_first | robot_second  # self-contacts are not judged here
        if not keep.any():
            return ContactSample(force, 0.0, [], slide)
        shape = np.where(robot_first, shape_a, shape_b)[keep]
        env = np.where(robot_first, geom[:, 1], geom[:, 0])[keep]
        robot_geom = np.where(robot_first, geom[:, 0], geom[:, 1])[keep]
        normal = self.normal_forces(data.contact.efc_address[:n][keep], data.contact.dim[:n][keep])
        # the contact frame's first row is the normal from geom1 to geom2: the push on geom2
        sign = np.where(robot_first, -1.0, 1.0)[keep]
        push = sign[:, None] * data.contact.frame[:n][keep][:, :3]
        points = data.contact.pos[:n][keep]
        surface = np.full(len(shape), FLOOR)
        on_obstacle = env == self.obstacle
        if on_obstacle.any():
            surface[on_obstacle] = self.obstacle_faces(push[on_obstacle])
        force += np.bincount(shape * len(SURFACES) + surface, weights=normal,
                             minlength=force.size).reshape(force.shape)
        deepest = max(0.0, -float(data.contact.dist[:n][keep].min()))
        if with_slide:
            slide = self.sliding_velocity(shape, robot_geom, points, push, normal)
        centres = self.pressure_centres(shape, surface, points, push, normal) if with_points else []
        return ContactSample(force, deepest, centres, slide)

    def sliding_velocity(self, shape, robot_geom, points, push, normal) -> np.ndarray:
        """(S, 3): per shape, the force-weighted tangential velocity of the robot's material points at its
        contacts (the environment is static).  A shape rolling or pivoting on its contact does not slide
        there, however far a point fixed on it travels."""
        model, data = self.model, self.data
        body = model.geom_bodyid[robot_geom]
        # cvel is [angular; linear] at the subtree centre of mass of the body's root (MuJoCo's c-frame)
        twist = data.cvel[body]
        origin = data.subtree_com[model.body_rootid[body]]
        velocity = twist[:, 3:] + cross_rows(twist[:, :3], points - origin)
        tangential = velocity - np.einsum("ij,ij->i", velocity, push)[:, None] * push
        count = len(self.shape_names)
        total = np.bincount(shape, weights=normal, minlength=count)
        rows = (3 * shape[:, None] + np.arange(3)).ravel()  # (shape, axis) of every weighted component
        out = np.bincount(rows, weights=(normal[:, None] * tangential).ravel(), minlength=3 * count).reshape(count, 3)
        loaded = total > 0
        out[loaded] /= total[loaded, None]
        return out

    @staticmethod
    def pressure_centres(shape, surface, points, push, normal) -> list:
        """One (centre of pressure, mean push direction, total normal force) per touching shape and surface
        (a foot box flat on the floor touches at its four corners: one point, one arrow)."""
        out = []
        for key in sorted(set(zip(shape.tolist(), surface.tolist()))):
            rows = (shape == key[0]) & (surface == key[1])
            total = float(normal[rows].sum())
            weights = normal[rows] / total if total > 0 else np.full(rows.sum(), 1.0 / rows.sum())
            direction = weights @ push[rows]
            out.append((weights @ points[rows], direction / (np.linalg.norm(direction) or 1.0), total))
        return out


def _steps_per(rate_hz: float, timestep: float, name: str) -> int:
    steps = 1.0 / (float(rate_hz) * timestep)
    if steps < 1 or abs(steps - round(steps)) > 1e-6:
        raise ConfigError(f"validate.{name}={rate_hz} Hz is not a whole divisor of the physics rate "
                          f"{1 / timestep:g} Hz")
    return int(round(steps))


def settle(scene, q0: np.ndarray, reader: ContactReader, params: dict) -> dict:
    """Place the first posture just out of contact, drop it and let the servos hold it."""
    model, data = scene.model, scene.data
    q = np.array(q0, dtype=float)
    scene.set_qpos_from_pin(q)
    deepest = reader.read().deepest
    lift = deepest + float(params["settle_clearance_m"]) if deepest > 0 else 0.0
    q[2] += lift
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    steps = int(round(float(params["settle_time_s"]) / model.opt.timestep))
    if steps > 0:
        mujoco.mj_step(model, data, nstep=steps)
    settled_z = scene.pin_q_from_qpos()[2]
    return {"lift_m": round(lift, 6), "time_s": round(steps * model.opt.timestep, 6),
            "base_drop_m": round(float(q0[2] - settled_z), 6)}


def simulate(scene, plan: Plan, params: dict, obstacle_size) -> SimLog:
    """Settle, play and hold the plan; return the log."""
    model, data, robot = scene.model, scene.data, scene.robot
    dt = model.opt.timestep
    per_log = _steps_per(params["log_rate_hz"], dt, "log_rate_hz")
    per_mcap = _steps_per(params["mcap_rate_hz"], dt, "mcap_rate_hz")
    if per_mcap % per_log:
        raise ConfigError("validate.mcap_rate_hz must divide validate.log_rate_hz")
    reader = ContactReader(scene, obstacle_size)
    settle_info = settle(scene, plan.q_at(robot, plan.time_s[0]), reader, params)

    plan_steps = int(round(plan.duration_s / dt))
    total = plan_steps + int(round(float(params["final_hold_s"]) / dt))
    total -= total % per_log  # end on a logged sample
    step_times = plan.time_s[0] + np.arange(total + 1) * dt
    actuator_of = [scene.actuator_index[name] for name in plan.joint_names]
    targets = np.empty((total + 1, model.nu))
    clamped = np.minimum(step_times, plan.time_s[-1])
    targets[:, actuator_of] = plan.joints_at(clamped)
    press = ContactPress(robot, plan, reader.shape_names, params) if float(params["press_force_n"]) > 0 else None
    per_press = _steps_per(params["press_rate_hz"], dt, "press_rate_hz")
    offset_from = offset_to = np.zeros(len(actuator_of))
    ramp_fractions = np.arange(1, per_press + 1) / per_press  # the offset moves linearly between updates

    site_ids = [model.site(robot.contact_links[link].frame).id for link in LINKS]
    qpos_of = [scene.qpos_index[name] for name in plan.joint_names]
    dof_of = [scene.dof_index[name] for name in plan.joint_names]
    free_adr = model.joint(FREE_JOINT).qposadr[0]
    bodies = [model.body(i).name for i in range(1, model.nbody)]

    n_log = total // per_log + 1
    log = SimLog(time_s=np.arange(n_log) * per_log * dt, final_hold=np.zeros(n_log, bool),
                 base_pos=np.zeros((n_log, 3)), base_quat=np.zeros((n_log, 4)),
                 joints=np.zeros((n_log, len(qpos_of))), torque=np.zeros((n_log, len(qpos_of))),
                 frame_pos=np.zeros((n_log, len(LINKS), 3)),
                 shape_force=np.zeros((n_log, len(reader.shape_names), len(SURFACES))),
                 penetration=np.zeros(n_log), slide_velocity=np.zeros((n_log, len(reader.shape_names), 3)),
                 shape_names=reader.shape_names, body_names=bodies,
                 settle=settle_info)
    log.final_hold = log.time_s > plan.duration_s + 1e-9

    def record(row: int, step: int) -> None:
        log.base_pos[row] = data.qpos[free_adr:free_adr + 3]
        log.base_quat[row] = data.qpos[free_adr + 3:free_adr + 7]
        log.joints[row] = data.qpos[qpos_of]
        log.torque[row] = data.actuator_force[actuator_of]
        log.frame_pos[row] = data.site_xpos[site_ids]
        with_points = step % per_mcap == 0
        sample = reader.read(with_points, with_slide=True)
        log.shape_force[row], log.penetration[row], points = sample.force, sample.deepest, sample.centres
        log.slide_velocity[row] = sample.slide
        if with_points:
            log.frames.append((float(log.time_s[row]), data.xpos[1:].copy(), data.xquat[1:].copy(), points,
                               log.joints[row].copy(), data.qvel[dof_of].copy(), log.torque[row].copy()))

    record(0, 0)
    with Progress("validate", total=total) as bar:
        for step in range(1, total + 1):
            if press is not None and (step - 1) % per_press == 0:
                offset_from = offset_to
                # the forces logged last (at most one log interval ago): the press is ten times slower
                offset_to = press.update(float(clamped[step - 1]), log.shape_force[(step - 1) // per_log],
                                         per_press * dt)
                block = slice(step, min(step + per_press, total + 1))
                ramp = ramp_fractions[:block.stop - block.start, None]
                targets[block, actuator_of] += offset_from + (offset_to - offset_from) * ramp
            data.ctrl[:] = targets[step]
            mujoco.mj_step(model, data)
            if step % per_log == 0:
                record(step // per_log, step)
                bar.advance(per_log, note=f"{log.time_s[step // per_log]:.1f} s simulated")
    return log
