"""The MuJoCo scene for COMAN, built from the same URDF as the Pinocchio model.

MjSpec reads models/coman/coman.urdf (capsules and boxes as geoms, visuals
discarded, massless fixed links fused into their parents), then this module
adds what a URDF cannot say:

- a free joint ``root`` on the Waist (a compiled URDF is fixed to the world);
- the floor plane (z = 0) and the obstacle box: near face on the plane
  x = origin_x, centred on y = origin_y, spanning z in [origin_z, origin_z + height];
- the contact frames as sites (their links are fused away);
- position servos on all 23 joints, force-limited to the effort limits;
- the `implicitfast` integrator (Euler chatters with stiff servos);
- one friction coefficient on every geom (the planner's);
- self-contact exactly between the shapes of the checked self-collision pairs
  (Robot.self_collision_pairs: every pair more than three joints apart and
  clear at the zero posture), as explicit geom pairs: every robot body pair is
  excluded from MuJoCo's own contact filter, which works per body and would
  also collide a checked pair's body-mates (LForearm rides on the LElb body).

Added geoms have density 0 so they add no mass. Joints map by name, never by
position: MuJoCo orders qpos differently from Pinocchio.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from models.robot import ROOT_JOINT, Robot, load_robot, model_params

FREE_JOINT = "root"
SITE_FRAMES_EXTRA = ("l_wrist", "r_wrist", "torso")  # reference frames worth seeing in MuJoCo too


@dataclass
class MujocoScene:
    model: mujoco.MjModel
    data: mujoco.MjData
    robot: Robot
    qpos_index: dict[str, int]  # hinge joint name -> qpos address
    dof_index: dict[str, int]  # hinge joint name -> qvel address
    actuator_index: dict[str, int]  # joint name -> actuator id
    geom_index: dict[str, int] = field(default_factory=dict)  # shape name -> geom id

    # ------------------------------------------------------------ state mapping
    def set_qpos_from_pin(self, q, v=None) -> None:
        """Copy a Pinocchio configuration into data.qpos (and zero or set the velocities)."""
        q = np.asarray(q, dtype=float)
        adr = self.model.joint(FREE_JOINT).qposadr[0]
        self.data.qpos[adr:adr + 3] = q[:3]
        x, y, z, w = q[3:7]
        self.data.qpos[adr + 3:adr + 7] = (w, x, y, z)
        for name in self.robot.joint_names:
            self.data.qpos[self.qpos_index[name]] = q[self.robot.q_index[name]]
        self.data.qvel[:] = 0.0
        if v is not None:
            self.set_qvel_from_pin(v)
        mujoco.mj_forward(self.model, self.data)

    def set_qvel_from_pin(self, v) -> None:
        """Pinocchio's free-flyer velocity is (linear, angular) in the base frame; MuJoCo's free joint
        takes the linear velocity in the world and the angular one in the body frame."""
        v = np.asarray(v, dtype=float)
        adr = self.model.joint(FREE_JOINT).dofadr[0]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, self.data.qpos[self.model.joint(FREE_JOINT).qposadr[0] + 3:][:4])
        rot = rot.reshape(3, 3)
        self.data.qvel[adr:adr + 3] = rot @ v[:3]
        self.data.qvel[adr + 3:adr + 6] = v[3:6]
        for name in self.robot.joint_names:
            self.data.qvel[self.dof_index[name]] = v[self.robot.v_index[name]]

    def pin_q_from_qpos(self) -> np.ndarray:
        adr = self.model.joint(FREE_JOINT).qposadr[0]
        w, x, y, z = self.data.qpos[adr + 3:adr + 7]
        joints = {name: self.data.qpos[self.qpos_index[name]] for name in self.robot.joint_names}
        return self.robot.q_from_joints(self.data.qpos[adr:adr + 3], (w, x, y, z), joints)

    def hold(self, q) -> None:
        """Servo targets = the joint angles of a Pinocchio configuration."""
        for name in self.robot.joint_names:
            self.data.ctrl[self.actuator_index[name]] = q[self.robot.q_index[name]]

    # ------------------------------------------------------------ queries
    def site_position(self, frame: str) -> np.ndarray:
        return self.data.site(frame).xpos.copy()

    def geom_distance(self, shape_a: str, shape_b: str, distmax: float = 1.0) -> float:
        """MuJoCo's signed distance between two robot shapes (capped at distmax)."""
        return float(mujoco.mj_geomDistance(self.model, self.data, self.geom_index[shape_a],
                                            self.geom_index[shape_b], distmax, None))

    @property
    def mass(self) -> float:
        return float(self.model.body_mass.sum())

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)


def _add_contact_sites(spec: mujoco.MjSpec, robot: Robot) -> None:
    frames = [c.frame for c in robot.contact_links.values()] + [f for f in SITE_FRAMES_EXTRA
                                                               if robot.model.existFrame(f)]
    for name in frames:
        frame = robot.model.frames[robot.frame_id(name)]
        body = robot.joint_links[robot.model.names[frame.parentJoint]]
        quat = pin.Quaternion(frame.placement.rotation).coeffs()  # x, y, z, w
        spec.body(body).add_site(name=name, pos=frame.placement.translation,
                                 quat=[quat[3], quat[0], quat[1], quat[2]], size=[0.008, 0, 0],
                                 rgba=[1.0, 0.2, 0.2, 1.0])


def _add_servos(spec: mujoco.MjSpec, robot: Robot, kp: float, kd: float, armature: float) -> None:
    for i, name in enumerate(robot.joint_names):
        spec.joint(name).armature = armature
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kd)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [robot.lower[i], robot.upper[i]]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-robot.effort_limit[i], robot.effort_limit[i]]


def _add_self_contacts(spec: mujoco.MjSpec, robot: Robot, friction: float) -> None:
    """Self-contact between the geoms of the checked pairs only: explicit pairs (which MuJoCo's body
    excludes do not filter) and every robot body pair excluded."""
    for a, b in itertools.combinations(sorted(set(robot.joint_links.values())), 2):
        spec.add_exclude(bodyname1=a, bodyname2=b)
    for a, b in robot.self_collision_pairs:
        spec.add_pair(geomname1=a, geomname2=b, condim=3, friction=[friction, friction, 0.005, 0.0001, 0.0001])


def add_world(spec: mujoco.MjSpec, obstacle_size, obstacle_origin, friction: float) -> None:
    world = spec.worldbody
    world.add_light(pos=[0, 0, 3], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], density=0,
                   rgba=[0.8, 0.8, 0.8, 1])
    if obstacle_size is not None:
        depth, width, height = obstacle_size
        ox, oy, oz = obstacle_origin
        world.add_geom(name="obstacle", type=mujoco.mjtGeom.mjGEOM_BOX, density=0,
                       size=[depth / 2, width / 2, height / 2], pos=[ox + depth / 2, oy, oz + height / 2],
                       rgba=[0.6, 0.45, 0.3, 1])
    for geom in spec.geoms:
        geom.friction = [friction, 0.005, 0.0001]


def build_mujoco_scene(obstacle_size="default", friction=None, kp=None, kd=None, timestep=None,
                       obstacle_origin=(0.0, 0.0, 0.0), armature=None, robot: Robot | None = None,
                       params: dict | None = None) -> MujocoScene:
    """COMAN on the floor in front of an obstacle box (``obstacle_size=None``: no obstacle).

    Unset arguments take ``params`` (a `model:` config section): by default the robot's own, else
    the one of config/defaults.yaml.
    """
    if params is None:
        params = robot.params if robot is not None else model_params()
    robot = robot or load_robot(params)
    obstacle_size = params["obstacle_size"] if obstacle_size == "default" else obstacle_size
    friction = params["friction"] if friction is None else friction
    kp = params["servo_kp"] if kp is None else kp
    kd = params["servo_kd"] if kd is None else kd
    timestep = params["timestep"] if timestep is None else timestep
    armature = params["armature"] if armature is None else armature

    spec = mujoco.MjSpec.from_file(str(robot.urdf_path))
    spec.modelname = "coman_scene"
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # MuJoCo's friction is a soft constraint: at the default impedance ratio of 1 a contact loaded below its
    # friction limit still creeps, and a robot held by four servo-stiff contacts slides away over seconds.
    # Elliptic cones with a high impedance ratio make friction as stiff as the normal direction (the
    # friction limit itself, mu, is unchanged).
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = float(params["impratio"])
    # MuJoCo's optional post-pass against the soft friction's creep (0: off)
    spec.option.noslip_iterations = int(params["noslip_iterations"])
    spec.body(robot.joint_links[ROOT_JOINT]).add_freejoint(name=FREE_JOINT)
    _add_contact_sites(spec, robot)
    _add_servos(spec, robot, kp, kd, armature)
    _add_self_contacts(spec, robot, friction)
    add_world(spec, obstacle_size, obstacle_origin, friction)
    model = spec.compile()
    data = mujoco.MjData(model)
    scene = MujocoScene(
        model=model, data=data, robot=robot,
        qpos_index={n: int(model.joint(n).qposadr[0]) for n in robot.joint_names},
        dof_index={n: int(model.joint(n).dofadr[0]) for n in robot.joint_names},
        actuator_index={n: int(model.actuator(n).id) for n in robot.joint_names},
        geom_index={s.name: int(model.geom(s.name).id) for s in robot.shapes},
    )
    scene.set_qpos_from_pin(robot.home_q())
    scene.hold(robot.home_q())
    return scene
