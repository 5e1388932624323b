"""Stage validate: play the plan on COMAN in MuJoCo physics and judge it.

The robot scene (models.build_mujoco_scene): COMAN on a floating root, the
floor, the robot obstacle of scene.yaml, friction = the planner's μ
(model.friction), position servos on all 23 joints with the model section's
gains (servo_kp, servo_kd), torque-limited to the URDF's 50 Nm, implicitfast
integrator, model.timestep step. The plan's first posture is settled on the
floor, the trajectory played as servo targets interpolated at the physics
rate (with the planned hand, elbow and knee contacts pressed into their
surfaces until they carry load: press.py; load moved between the contacts into their friction cones:
distribute.py), and the final posture held for validate.final_hold_s (simulate.py);
the criteria of evaluate.py / criteria.py give the verdict.

Artifacts: validation.json, sim.parquet, sim.mcap (schemas/validate.py), and with validate.video
(`--video`) sim.mp4 (video.py).
The summary carries "verdict"; `mcplan stage validate` exits 1 on "fail".
"""

from __future__ import annotations

from pathlib import Path

from mcplan.artifacts import write_json_atomic
from models import build_mujoco_scene, load_robot
from schemas.transitions import STAGE_CONTACTS, TRAJECTORY
from schemas.validate import MCAP, SIM, VALIDATION, VIDEO
from stages.validate.evaluate import evaluate
from stages.validate.plan_input import Plan, load_plan
from stages.validate.record import sim_table, write_sim_mcap
from stages.validate.simulate import SimLog, simulate

CONSUMES = {"transitions": (TRAJECTORY, STAGE_CONTACTS)}  # files read, per upstream stage
RAW_INPUTS = ("scene.yaml",)
PARAM_SECTIONS = ("validate", "model")

__all__ = ["CONSUMES", "RAW_INPUTS", "PARAM_SECTIONS", "run", "validate_plan", "Plan", "SimLog", "load_plan"]


def validate_plan(plan: Plan, params: dict, model_params: dict, obstacle_size) -> tuple[dict, SimLog, dict, object]:
    """Simulate and judge one plan: (validation dict, log, per-sample series, scene)."""
    robot = load_robot(model_params)
    scene = build_mujoco_scene(obstacle_size=tuple(obstacle_size) if obstacle_size is not None else None,
                               friction=float(model_params["friction"]), robot=robot, params=model_params)
    log = simulate(scene, plan, params, obstacle_size)
    validation, series = evaluate(plan, log, robot, params)
    return validation, log, series, scene


def write_artifacts(out_dir: Path, validation: dict, log: SimLog, series: dict, scene, params: dict,
                    obstacle_size, write_parquet, metadata: dict) -> None:
    """validation.json, sim.parquet (through ``write_parquet(table, name)``) and sim.mcap into out_dir."""
    robot = scene.robot
    write_json_atomic(Path(out_dir) / VALIDATION, validation)
    write_parquet(sim_table(log, series, robot, robot.joint_names), SIM)
    write_sim_mcap(Path(out_dir) / MCAP, log, scene, robot.joint_names, params, obstacle_size, metadata)


def run(ctx) -> dict:
    model_params = ctx.section("model")
    robot = load_robot(model_params)
    plan = load_plan(ctx.upstream_file("transitions", TRAJECTORY),
                     ctx.upstream_file("transitions", STAGE_CONTACTS), robot.joint_names)
    obstacle_size = [float(v) for v in ctx.scene["robot"]["obstacle"]["size"]]
    if ctx.params["video"]:
        from stages.validate.video import check_offscreen, render_video  # OpenGL: imported only when asked for
        check_offscreen()
    validation, log, series, scene = validate_plan(plan, ctx.params, model_params, obstacle_size)
    write_artifacts(ctx.out_dir, validation, log, series, scene, ctx.params, obstacle_size,
                    ctx.write_parquet, ctx.metadata())
    extra = {}
    if ctx.params["video"]:
        extra["video_frames"] = render_video(ctx.out_dir / VIDEO, scene, log, plan, ctx.params)
    criteria = validation["criteria"]
    return {**extra, "verdict": validation["verdict"], "failed": validation["failed"],
            "failed_values": {name: {k: criteria[name][k] for k in ("value", "comparison", "threshold", "unit")}
                              for name in validation["failed"]},
            "simulated_s": validation["duration_s"], "contact_stages": len(validation["contact_stages"])}
