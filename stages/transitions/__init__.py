"""Stage transitions: collision-free, quasi-static motions between the stage postures, as one trajectory.

For every transition Ci -> Ci+1 of the robot's contact plan (the postures
stage's postures.parquet: contact sets and q*), a sequence of IK-tracked phases with the supports held by the
hard priority level — shift, lift, move, place, settle — and a hold of each
stage posture (phases.py), time-parameterised with minimum-jerk scaling under
a joint speed cap at rate_hz (timing.py), then every sample checked with FCL
and the stability measure (checks.py).  A transition that cannot be made
collision-free or stable raises a StageError naming the transition and phase.

    inputs.py    postures.parquet -> ContactStageSpec per contact stage
    geometry.py  obstacles, surfaces, limbs, contact points
    tracking.py  the IK of one phase (levels, dampers) and its node-by-node tracking
    phases.py    the phases of one transition
    timing.py    spline + minimum-jerk time scaling
    checks.py    per-sample metrics and the checks
    motion.py    the whole motion
    artifacts.py trajectory.parquet, stage_contacts.parquet, transitions.parquet, trajectory.mcap

Artifacts: schemas/transitions.py.
"""

from __future__ import annotations

from models import load_robot
from schemas.postures import POSTURES
from schemas.transitions import MCAP, STAGE_CONTACTS, SUMMARY, TRAJECTORY
from stages.transitions.artifacts import stage_contacts_table, summary_table, trajectory_table, write_mcap
from stages.transitions.checks import closest_self_pair
from stages.transitions.inputs import ContactStageSpec, read_contact_stage_specs
from stages.transitions.motion import Motion, plan_motion

CONSUMES = {"postures": (POSTURES,)}  # files read, per upstream stage (the robot's contact stages are in it)
RAW_INPUTS = ("scene.yaml",)
PARAM_SECTIONS = ("transitions", "postures", "model")

__all__ = ["CONSUMES", "RAW_INPUTS", "PARAM_SECTIONS", "run", "plan_motion", "read_contact_stage_specs",
           "ContactStageSpec", "Motion"]


def run(ctx) -> dict:
    model_params = ctx.section("model")
    robot = load_robot(model_params)
    specs = read_contact_stage_specs(ctx.upstream_file("postures", POSTURES), robot)
    obstacle_size = [float(v) for v in ctx.scene["robot"]["obstacle"]["size"]]
    motion = plan_motion(robot, specs, obstacle_size, ctx.params, ctx.section("postures"), model_params)
    rate = float(ctx.params["rate_hz"])
    ctx.write_parquet(trajectory_table(robot, motion), TRAJECTORY)
    ctx.write_parquet(stage_contacts_table(robot, specs), STAGE_CONTACTS)
    summary = summary_table(robot, motion, specs, rate)
    ctx.write_parquet(summary, SUMMARY)
    write_mcap(ctx.out_dir / MCAP, robot, motion, obstacle_size, float(ctx.params["mcap_rate_hz"]), ctx.metadata())
    m = motion.metrics
    return {"contact_stages": len(specs), "samples": int(len(motion.time_s)),
            "duration_s": round(float(motion.time_s[-1]), 3),
            "min_clearance_m": round(float(m.clearance_m.min()), 5),
            "min_margin_n": round(float(m.stability_margin_n.min()), 3),
            "max_torque_ratio": round(float(m.torque_ratio.max()), 4),
            "max_support_drift_m": round(float(m.drift_m.max()), 6),
            "min_self_distance": closest_self_pair(m, motion.time_s)}
