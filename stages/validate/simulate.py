"""Play a plan on COMAN in MuJoCo and log what happens.

1. Settle: the plan's first posture is placed in the scene, lifted out of any
   penetration to ``settle_clearance_m`` above contact, then dropped: the
   servos hold that posture for ``settle_time_s`` while gravity brings the
   robot onto its supports. The log's time 0 is the end of settling.
2. Play: at every physics step the servo targets are the plan's joint angles
   interpolated linearly at that instant.
3. Hold: the servos hold the final posture for ``final_hold_s``.

Every ``1 / log_rate_hz`` the log records the base pose, joints, servo
torques, contact frames (MuJoCo sites) and the normal force of every contact
between a robot shape and the floor or an obstacle face; every
``1 / mcap_rate_hz`` it also keeps body poses and contact points for sim.mcap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from mcplan.errors import ConfigError
from schemas import LINKS
from schemas.transitions import SURFACES
from stages.validate.plan import Plan

FLOOR, TOP = SURFACES.index("floor"), SURFACES.index("obstacle_top")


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
    shape_names: list[str]          # robot shapes, models' Robot.shapes order
    body_names: list[str]           # MuJoCo bodies of the robot, for sim.mcap
    settle: dict
    frames: list = field(default_factory=list)  # sim.mcap samples: (t, body poses, contacts, joints, velocities)


class ContactReader:
    """Sorts MuJoCo's contacts into (robot shape, surface, normal force, penetration)."""

    def __init__(self, scene, obstacle_size):
        model = scene.model
        self.model, self.data = model, scene.data
        self.shape_names = [s.name for s in scene.robot.shapes]
        self.shape_of_geom = {scene.geom_index[name]: i for i, name in enumerate(self.shape_names)}
        self.floor = model.geom("floor").id
        self.obstacle = model.geom("obstacle").id if obstacle_size is not None else -1
        self.size = None if obstacle_size is None else np.asarray(obstacle_size, dtype=float)
        self._wrench = np.zeros(6)

    def obstacle_face(self, point: np.ndarray) -> int:
        """The face of the obstacle box (near face x = 0, centred on y = 0) nearest to a point on it."""
        depth, width, height = self.size
        gaps = {"obstacle_top": abs(point[2] - height), "obstacle_front": abs(point[0]),
                "obstacle_back": abs(point[0] - depth), "obstacle_left": abs(point[1] - width / 2),
                "obstacle_right": abs(point[1] + width / 2)}
        return SURFACES.index(min(gaps, key=gaps.get))

    def read(self, with_points: bool = False):
        """(force (S, F), deepest penetration m, [(point, push direction, force)] if with_points)."""
        data = self.data
        force = np.zeros((len(self.shape_names), len(SURFACES)))
        deepest, points = 0.0, []
        for i in range(data.ncon):
            g1, g2 = data.contact.geom[i]
            if g1 in self.shape_of_geom and g2 in (self.floor, self.obstacle):
                robot_geom, env_geom, sign = g1, g2, -1.0
            elif g2 in self.shape_of_geom and g1 in (self.floor, self.obstacle):
                robot_geom, env_geom, sign = g2, g1, 1.0
            else:
                continue  # self-contact
            mujoco.mj_contactForce(self.model, data, i, self._wrench)
            normal_force = self._wrench[0]
            point = data.contact.pos[i]
            surface = FLOOR if env_geom == self.floor else self.obstacle_face(point)
            force[self.shape_of_geom[robot_geom], surface] += normal_force
            deepest = max(deepest, -float(data.contact.dist[i]))
            if with_points:
                # the frame's first row is the normal from geom1 to geom2: the push on geom2
                points.append((point.copy(), sign * data.contact.frame[i][:3].copy(), float(normal_force)))
        return force, deepest, points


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
    _, deepest, _ = reader.read()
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
    targets[:, actuator_of] = plan.joints_at(np.minimum(step_times, plan.time_s[-1]))

    site_ids = [model.site(robot.contact_links[link].frame).id for link in LINKS]
    qpos_of = [scene.qpos_index[name] for name in plan.joint_names]
    dof_of = [scene.dof_index[name] for name in plan.joint_names]
    free_adr = model.joint("root").qposadr[0]
    bodies = [model.body(i).name for i in range(1, model.nbody)]

    n_log = total // per_log + 1
    log = SimLog(time_s=np.arange(n_log) * per_log * dt, final_hold=np.zeros(n_log, bool),
                 base_pos=np.zeros((n_log, 3)), base_quat=np.zeros((n_log, 4)),
                 joints=np.zeros((n_log, len(qpos_of))), torque=np.zeros((n_log, len(qpos_of))),
                 frame_pos=np.zeros((n_log, len(LINKS), 3)),
                 shape_force=np.zeros((n_log, len(reader.shape_names), len(SURFACES))),
                 penetration=np.zeros(n_log), shape_names=reader.shape_names, body_names=bodies,
                 settle=settle_info)
    log.final_hold = log.time_s > plan.duration_s + 1e-9

    def record(row: int, step: int) -> None:
        log.base_pos[row] = data.qpos[free_adr:free_adr + 3]
        log.base_quat[row] = data.qpos[free_adr + 3:free_adr + 7]
        log.joints[row] = data.qpos[qpos_of]
        log.torque[row] = data.actuator_force[actuator_of]
        log.frame_pos[row] = data.site_xpos[site_ids]
        with_points = step % per_mcap == 0
        log.shape_force[row], log.penetration[row], points = reader.read(with_points)
        if with_points:
            log.frames.append((float(log.time_s[row]), data.xpos[1:].copy(), data.xquat[1:].copy(), points,
                               log.joints[row].copy(), data.qvel[dof_of].copy(), log.torque[row].copy()))

    record(0, 0)
    for step in range(1, total + 1):
        data.ctrl[:] = targets[step]
        mujoco.mj_step(model, data)
        if step % per_log == 0:
            record(step // per_log, step)
    return log
