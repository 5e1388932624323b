"""Play a plan on COMAN in MuJoCo and log what happens.

1. Settle: the plan's first posture is placed in the scene, lifted out of any
   penetration to ``settle_clearance_m`` above contact, then dropped: the
   servos hold that posture for ``settle_time_s`` while gravity brings the
   robot onto its supports. The log's time 0 is the end of settling.
2. Play: at every physics step the servo targets are the plan's joint angles
   interpolated linearly at that instant, plus the contact press (press.py:
   the active hand, elbow and knee contacts pressed into their surfaces until
   each carries validate.press_force_n) and the internal-force distribution
   (distribute.py: load moved between the active contacts into their friction
   cones, the net force and moment kept), both updated every 1 / press_rate_hz from
   the forces measured and ramped linearly in between.
3. Hold: the servos hold the final posture for ``final_hold_s``.

Every ``1 / log_rate_hz`` the log records the base pose, joints, servo
torques, contact frames (MuJoCo sites), the normal force of every contact
between a robot shape and the floor or an obstacle face (the face whose normal
is closest to the contact's push), each shape's sliding velocity there and the
normal force each shape takes from self-contacts (the checked self-collision
pairs, models/mujoco_scene.py); every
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
from stages.validate.distribute import InternalForces
from stages.validate.plan_input import Plan
from stages.validate.press import ContactPress

FLOOR = SURFACES.index("floor")
_FORCE_ROWS = np.arange(3)  # an elliptic contact's normal and two tangential constraint rows


class ContactSample(NamedTuple):
    force: np.ndarray       # (S, F) normal force per robot shape and surface, N
    deepest: float          # deepest robot-environment penetration, m
    centres: list           # [(centre of pressure, push direction, force)] per touching shape and surface
    slide: np.ndarray       # (S, 3) force-weighted sliding velocity at each shape's contacts, m/s
    friction: np.ndarray    # (S, 3) friction force on each shape (the tangential part of its contact forces), N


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
    self_force: np.ndarray          # (N, S) normal force per robot shape from other robot shapes (self-contact), N
    penetration: np.ndarray         # (N,) m
    slide_velocity: np.ndarray      # (N, S, 3) m/s, force-weighted sliding velocity at each shape's contacts
    friction_force: np.ndarray      # (N, S, 3) N, friction force on each shape (tangential contact force)
    friction_coefficient: float     # mu of the scene's floor and obstacle
    shape_names: list[str]          # robot shapes, models' Robot.shapes order
    body_names: list[str]           # MuJoCo bodies of the robot, for sim.mcap
    settle: dict
    frames: list = field(default_factory=list)  # sim.mcap samples: (t, body poses, contacts, joints, velocities)

    def link_shapes(self, robot) -> list[int]:
        """The index in shape_names of the touching shape of every contact link, in LINKS order."""
        return [self.shape_names.index(robot.contact_links[link].shape) for link in LINKS]


class ContactRows(NamedTuple):
    """Robot-environment contacts, one row each, of one or more logged samples."""
    sample: np.ndarray      # (n,) index of the sample the contact belongs to
    shape: np.ndarray       # (n,) robot shape (Robot.shapes order)
    surface: np.ndarray     # (n,) SURFACES index
    normal: np.ndarray      # (n,) normal force, N
    push: np.ndarray        # (n, 3) direction of the push on the robot
    point: np.ndarray       # (n, 3) contact point
    dist: np.ndarray        # (n,) signed distance (negative: penetration), m
    velocity: np.ndarray    # (n, 3) velocity of the robot's material point at the contact, m/s
    friction: np.ndarray    # (n, 3) friction force on the robot (tangential to the push), N


class ContactReader:
    """Sorts MuJoCo's contacts into (robot shape, surface, normal force, penetration, sliding velocity,
    friction force).

    ``snapshot`` copies what is needed of the current contacts (a few array copies: it runs at every
    logged sample); ``rows`` sorts the snapshots of a whole run into robot-environment contacts and
    ``reduce`` sums them per sample, each in one vectorised pass; ``read`` does all three for the
    current state.
    A contact's force is what mj_contactForce reports, read straight from the constraint forces on
    the scene's elliptic cones (normal and two tangential rows); on pyramidal cones it is
    mj_contactForce itself (contact by contact, slower).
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
        self.geom_body = model.geom_bodyid.copy()
        # cvel is [angular; linear] at the subtree centre of mass of the body's root (MuJoCo's c-frame)
        self.robot_root = int(model.body_rootid[model.geom_bodyid[scene.geom_index[self.shape_names[0]]]])

    def obstacle_faces(self, push: np.ndarray) -> np.ndarray:
        """Surface index of the obstacle face whose outward normal is closest to each contact's push on the
        robot (n, 3): a shape resting on an edge is judged by the direction it is pushed, which its
        position (on both faces at once) cannot tell."""
        return self.face_index[np.argmax(push @ SURFACE_NORMALS[self.face_index].T, axis=1)]

    def contact_forces(self, address: np.ndarray, dim: np.ndarray) -> np.ndarray:
        """(n, 3) force on geom2 of each contact in its contact frame (normal, then along the two tangents):
        the constraint force's first three rows for elliptic cones (a frictionless contact has only the
        first), what mj_contactForce recovers from the edges for pyramidal ones."""
        n = len(address)
        efc = self.data.efc_force
        if not self.elliptic:
            out, wrench = np.zeros((n, 3)), np.zeros(6)
            for i in range(n):
                mujoco.mj_contactForce(self.model, self.data, i, wrench)
                out[i] = wrench[:3]
            return out
        if len(efc) == 0:
            return np.zeros((n, 3))
        out = efc[np.minimum(np.maximum(address, 0)[:, None] + _FORCE_ROWS, len(efc) - 1)]
        out[address < 0] = 0.0
        out[dim < 3, 1:] = 0.0
        return out

    def snapshot(self) -> tuple | None:
        """The current contacts, as copies: (geom pairs, contact-frame forces, contact frame (normal and
        tangents), point, distance, twists of both geoms' bodies, the robot's c-frame origin); None without
        contacts."""
        data = self.data
        n = data.ncon
        if n == 0:
            return None
        contact = data.contact
        geom = contact.geom[:n].copy()
        return (geom, self.contact_forces(contact.efc_address[:n], contact.dim[:n]), contact.frame[:n].copy(),
                contact.pos[:n].copy(), contact.dist[:n].copy(), data.cvel[self.geom_body[geom]],
                data.subtree_com[self.robot_root].copy())

    @staticmethod
    def _stacked(snapshots: list) -> tuple | None:
        """(sample of each contact, then the snapshots' arrays concatenated) or None without contacts."""
        taken = [(i, snap) for i, snap in enumerate(snapshots) if snap is not None]
        if not taken:
            return None
        counts = [len(snap[0]) for _, snap in taken]
        sample = np.repeat([i for i, _ in taken], counts)
        origin = np.repeat(np.array([snap[6] for _, snap in taken]), counts, axis=0)
        return (sample, *(np.concatenate([snap[k] for _, snap in taken]) for k in range(6)), origin)

    def self_forces(self, snapshots: list) -> np.ndarray:
        """(N, S): per snapshot, the normal force each robot shape takes from self-contacts (a contact between
        two robot shapes counts for both)."""
        force = np.zeros((len(snapshots), len(self.shape_names)))
        stacked = self._stacked(snapshots)
        if stacked is None:
            return force
        sample, geom, local = stacked[:3]
        shape_a, shape_b = self.shape_of_geom[geom[:, 0]], self.shape_of_geom[geom[:, 1]]
        both = (shape_a >= 0) & (shape_b >= 0)
        for shape in (shape_a, shape_b):
            np.add.at(force, (sample[both], shape[both]), local[both, 0])
        return force

    def rows(self, snapshots: list) -> ContactRows:
        """The robot-environment rows of a list of snapshots (None entries: samples without contacts)."""
        stacked = self._stacked(snapshots)
        if stacked is None:
            empty = np.zeros((0, 3))
            return ContactRows(np.zeros(0, int), np.zeros(0, int), np.zeros(0, int), np.zeros(0), empty, empty,
                               np.zeros(0), empty, empty)
        sample, geom, local, frame, point, dist, twist, origin = stacked
        shape_a, shape_b = self.shape_of_geom[geom[:, 0]], self.shape_of_geom[geom[:, 1]]
        robot_first = (shape_a >= 0) & self.is_env[geom[:, 1]]
        keep = robot_first | ((shape_b >= 0) & self.is_env[geom[:, 0]])  # self-contacts: self_forces
        robot_first = robot_first[keep]
        shape = np.where(robot_first, shape_a[keep], shape_b[keep])
        env = np.where(robot_first, geom[keep, 1], geom[keep, 0])
        # the contact frame's first row is the normal from geom1 to geom2: the push on geom2
        on_robot = np.where(robot_first, -1.0, 1.0)[:, None]
        frame, local = frame[keep], local[keep]
        push = on_robot * frame[:, :3]
        friction = on_robot * (local[:, 1:2] * frame[:, 3:6] + local[:, 2:] * frame[:, 6:])
        point = point[keep]
        body_twist = np.where(robot_first[:, None], twist[keep, 0], twist[keep, 1])
        velocity = body_twist[:, 3:] + cross_rows(body_twist[:, :3], point - origin[keep])
        surface = np.full(len(shape), FLOOR)
        on_obstacle = env == self.obstacle
        if on_obstacle.any():
            surface[on_obstacle] = self.obstacle_faces(push[on_obstacle])
        return ContactRows(sample[keep], shape, surface, local[:, 0], push, point, dist[keep], velocity, friction)

    def reduce(self, rows: ContactRows, samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per sample: the force per shape and surface (N, S, F), the deepest penetration (N,), the sliding
        velocity per shape (N, S, 3) and the friction force per shape (N, S, 3)."""
        shapes, faces = len(self.shape_names), len(SURFACES)
        force = np.bincount((rows.sample * shapes + rows.shape) * faces + rows.surface, weights=rows.normal,
                            minlength=samples * shapes * faces).astype(float).reshape(samples, shapes, faces)
        deepest = np.zeros(samples)
        np.maximum.at(deepest, rows.sample, -rows.dist)
        components = (3 * (rows.sample * shapes + rows.shape)[:, None] + np.arange(3)).ravel()
        friction = np.bincount(components, weights=rows.friction.ravel(),
                               minlength=3 * samples * shapes).astype(float).reshape(samples, shapes, 3)
        return force, deepest, self.sliding_velocity(rows, samples), friction

    def sliding_velocity(self, rows: ContactRows, samples: int) -> np.ndarray:
        """(N, S, 3): per sample and shape, the force-weighted tangential velocity of the robot's material
        points at its contacts (the environment is static).  A shape rolling or pivoting on its contact
        does not slide there, however far a point fixed on it travels."""
        count = samples * len(self.shape_names)
        key = rows.sample * len(self.shape_names) + rows.shape
        tangential = rows.velocity - np.einsum("ij,ij->i", rows.velocity, rows.push)[:, None] * rows.push
        total = np.bincount(key, weights=rows.normal, minlength=count).astype(float)  # int when there are no rows
        components = (3 * key[:, None] + np.arange(3)).ravel()  # (sample, shape, axis) of every weighted component
        out = np.bincount(components, weights=(rows.normal[:, None] * tangential).ravel(),
                          minlength=3 * count).astype(float).reshape(count, 3)
        loaded = total > 0
        out[loaded] /= total[loaded, None]
        return out.reshape(samples, len(self.shape_names), 3)

    def pressure_centres(self, rows: ContactRows, samples: list[int]) -> list[list]:
        """For each of ``samples``: one (centre of pressure, mean push direction, total normal force) per
        touching shape and surface, in (shape, surface) order (a foot box flat on the floor touches at its
        four corners: one point, one arrow)."""
        mine = np.isin(rows.sample, samples)
        faces = len(SURFACES)
        key = (rows.sample[mine] * len(self.shape_names) + rows.shape[mine]) * faces + rows.surface[mine]
        groups, group_of = np.unique(key, return_inverse=True)  # sorted: by sample, then shape, then surface
        normal = rows.normal[mine]
        total = np.bincount(group_of, weights=normal, minlength=len(groups))
        count = np.bincount(group_of, minlength=len(groups))
        # a group pushing with no force at all is averaged evenly
        weight = np.where(total[group_of] > 0, normal / np.where(total > 0, total, 1.0)[group_of],
                          1.0 / count[group_of])

        def weighted(values):
            values = values[mine]
            return np.stack([np.bincount(group_of, weights=weight * values[:, k], minlength=len(groups))
                             for k in range(3)], axis=1)
        centre, direction = weighted(rows.point), weighted(rows.push)
        norm = np.linalg.norm(direction, axis=1, keepdims=True)
        direction = direction / np.where(norm > 0, norm, 1.0)
        sample_of_group = groups // (len(self.shape_names) * faces)
        out = {s: [] for s in samples}
        for g in range(len(groups)):
            out[int(sample_of_group[g])].append((centre[g], direction[g], float(total[g])))
        return [out[s] for s in samples]

    def read(self, with_points: bool = False) -> ContactSample:
        """The robot-environment contacts now: force per shape and surface, the deepest penetration, the
        sliding velocity per shape, and on request the centres of pressure."""
        rows = self.rows([self.snapshot()])
        force, deepest, slide, friction = self.reduce(rows, 1)
        centres = self.pressure_centres(rows, [0])[0] if with_points else []
        return ContactSample(force[0], float(deepest[0]), centres, slide[0], friction[0])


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


def controller_offsets(press, distribute, plan: Plan, t: float, sample: ContactSample, dt: float) -> np.ndarray:
    """The servo-target offsets (J,) of the contact press and the internal-force loop after their update at t."""
    offsets = [press.update(t, sample.force, dt)] if press is not None else []
    if distribute is not None:
        offsets.append(distribute.update(plan.active_contacts_at(t), t, sample.force, sample.friction, dt))
    return np.sum(offsets, axis=0)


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
    distribute = (InternalForces(robot, plan, reader.shape_names, params, model.actuator_gainprm[actuator_of, 0],
                                 float(model.geom_friction[reader.floor, 0]))
                  if float(params["distribute_gain_per_s"]) > 0 else None)
    per_press = _steps_per(params["press_rate_hz"], dt, "press_rate_hz")
    offset_from = offset_to = np.zeros(len(actuator_of))
    ramp_fractions = np.arange(1, per_press + 1) / per_press  # the offset moves linearly between updates

    site_ids = [model.site(robot.contact_links[link].frame).id for link in LINKS]
    qpos_of = [scene.qpos_index[name] for name in plan.joint_names]
    dof_of = [scene.dof_index[name] for name in plan.joint_names]
    free_adr = model.joint(FREE_JOINT).qposadr[0]
    bodies = [model.body(i).name for i in range(1, model.nbody)]

    n_log = total // per_log + 1
    time_s = np.arange(n_log) * per_log * dt
    state = {"base_pos": np.zeros((n_log, 3)), "base_quat": np.zeros((n_log, 4)),
             "joints": np.zeros((n_log, len(qpos_of))), "torque": np.zeros((n_log, len(qpos_of))),
             "frame_pos": np.zeros((n_log, len(LINKS), 3))}
    snapshots = []  # the contacts of every logged sample, reduced once the run is over
    mcap_rows, frames = [], []

    def record(row: int, step: int) -> None:
        state["base_pos"][row] = data.qpos[free_adr:free_adr + 3]
        state["base_quat"][row] = data.qpos[free_adr + 3:free_adr + 7]
        state["joints"][row] = data.qpos[qpos_of]
        state["torque"][row] = data.actuator_force[actuator_of]
        state["frame_pos"][row] = data.site_xpos[site_ids]
        snapshots.append(reader.snapshot())
        if step % per_mcap == 0:
            mcap_rows.append(row)
            frames.append([float(time_s[row]), data.xpos[1:].copy(), data.xquat[1:].copy(), None,
                           state["joints"][row].copy(), data.qvel[dof_of].copy(), state["torque"][row].copy()])

    record(0, 0)
    with Progress("validate", total=total) as bar:
        for step in range(1, total + 1):
            if (press is not None or distribute is not None) and (step - 1) % per_press == 0:
                offset_from = offset_to
                offset_to = controller_offsets(press, distribute, plan, float(clamped[step - 1]), reader.read(),
                                               per_press * dt)
                block = slice(step, min(step + per_press, total + 1))
                ramp = ramp_fractions[:block.stop - block.start, None]
                targets[block, actuator_of] += offset_from + (offset_to - offset_from) * ramp
            data.ctrl[:] = targets[step]
            mujoco.mj_step(model, data)
            if step % per_log == 0:
                record(step // per_log, step)
                bar.advance(per_log, note=f"{time_s[step // per_log]:.1f} s simulated")
    rows = reader.rows(snapshots)
    shape_force, penetration, slide_velocity, friction_force = reader.reduce(rows, n_log)
    for frame, centres in zip(frames, reader.pressure_centres(rows, mcap_rows)):
        frame[3] = centres
    return SimLog(time_s=time_s, final_hold=time_s > plan.duration_s + 1e-9, **state, shape_force=shape_force,
                  self_force=reader.self_forces(snapshots),
                  penetration=penetration, slide_velocity=slide_velocity, friction_force=friction_force,
                  friction_coefficient=float(model.geom_friction[reader.floor, 0]),
                  shape_names=reader.shape_names,
                  body_names=bodies, settle=settle_info, frames=[tuple(frame) for frame in frames])
