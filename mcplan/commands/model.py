"""`mcplan model`: load COMAN in Pinocchio and MuJoCo and print a summary with a short standing test."""

from __future__ import annotations

import numpy as np

from mcplan.config import load_config
from mcplan.errors import ConfigError


def configure(parser) -> None:
    parser.add_argument("--seconds", type=float, default=1.0, metavar="S",
                        help="length of the standing simulation in s (default 1)")
    parser.add_argument("--config", metavar="FILE", help="YAML file overriding config/defaults.yaml")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="model.KEY=VALUE",
                        help="override one parameter (repeatable)")


def run(args) -> int:
    if not args.seconds >= 0:
        raise ConfigError(f"--seconds must be >= 0, got {args.seconds}")
    params = load_config(args.config, args.sets)["model"]
    print(summary(params, args.seconds))
    return 0


def standing_test(scene, robot, seconds: float) -> dict:
    """Hold the home posture on the servos and report drift, tilt and the largest servo torque."""
    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    z0 = scene.data.qpos[2]
    steps = int(round(seconds / scene.model.opt.timestep))
    peak_torque = 0.0
    for _ in range(steps):
        scene.step()
        peak_torque = max(peak_torque, float(np.abs(scene.data.actuator_force).max()))
    up = scene.data.xmat[scene.model.body("DWYTorso").id].reshape(3, 3)[:, 2]
    return {"steps": steps, "height_change": float(scene.data.qpos[2] - z0),
            "tilt_deg": float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0)))), "peak_torque": peak_torque}


def summary(params: dict, seconds: float = 1.0) -> str:
    from models import build_mujoco_scene, load_robot

    robot = load_robot(params)
    scene = build_mujoco_scene(robot=robot, params=params)
    m = scene.model
    lines = [
        f"COMAN  {robot.urdf_path}",
        f"  Pinocchio: nq {robot.model.nq}, nv {robot.model.nv}, {len(robot.joint_names)} joints, "
        f"mass {robot.mass:.3f} kg",
        f"  MuJoCo:    nq {m.nq}, nv {m.nv}, {m.nu} position servos (kp {params['servo_kp']:g} Nm/rad, "
        f"kd {params['servo_kd']:g} Nm s/rad, |tau| <= {robot.effort_limit.max():g} Nm), "
        f"mass {scene.mass:.3f} kg, step {m.opt.timestep * 1000:g} ms, friction {params['friction']:g}",
        f"  joints: {' '.join(robot.joint_names)}",
        f"  collision shapes: {len(robot.shapes)} "
        f"({sum(s.kind == 'capsule' for s in robot.shapes)} capsules, "
        f"{sum(s.kind == 'box' for s in robot.shapes)} foot boxes); "
        f"{len(robot.shapes) * (len(robot.shapes) - 1) // 2} shape pairs",
        f"  self-collision: {robot.self_collision_rule.candidates} pairs more than "
        f"{robot.self_collision_rule.joints_apart_more_than} joints apart, "
        f"{len(robot.excluded_pairs)} excluded (closer than {robot.self_collision_rule.zero_posture_clearance_m:g} m "
        f"at the zero posture), self-collision pairs checked: {len(robot.self_collision_pairs)}",
        "  contact links:",
    ]
    data = robot.forward(robot.home_q())
    for name, c in robot.contact_links.items():
        p = robot.frame_position(data, c.frame)
        lines.append(f"    {name:7s} frame {c.frame:8s} shape {c.shape:9s} {c.chain:9s} "
                     f"precedence {c.precedence} weight {c.weight:g}   at home ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m")
    if seconds > 0:
        result = standing_test(scene, robot, seconds)
        lines.append(f"  standing {seconds:g} s on the servos ({result['steps']} steps): "
                     f"base height change {result['height_change'] * 1000:+.1f} mm, "
                     f"torso tilt {result['tilt_deg']:.2f} deg, peak servo torque {result['peak_torque']:.1f} Nm")
    return "\n".join(lines)
