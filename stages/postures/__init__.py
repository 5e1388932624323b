"""Stage postures: one optimised whole-body posture per contact stage.

Reads contacts/contact_stages.parquet (contact sets, supports, reference links,
soft weights) and retarget/contact_refs.parquet + posture_hints.parquet (the
scaled demonstrated contact points and the per-stage joint hints); writes
postures.parquet and postures.mcap (schemas/postures.py).

    geometry.py     surfaces of the robot scene, collision model, contact points for the stability LP
    formulation.py  a stage as priority levels of stages.ik tasks, and its solve loop
    evaluate.py     the checks a posture must pass, and the binding one when it fails
    placement.py    contact placement: pattern search of new targets for the stability margin
    sequence.py     the contact stages in order, supports held, C0 foot look-ahead
    artifacts.py    the Parquet table and the MCAP recording

A stage that cannot be solved raises StageError naming the stage, the check
that binds and by how much; the runner then writes no artifact.
"""

from __future__ import annotations

import pandas as pd

from mcplan.errors import StageError
from models import load_robot
from schemas.contacts import CONTACT_STAGES
from schemas.retarget import CONTACT_REFS, POSTURE_HINTS

CONSUMES = {"contacts": (CONTACT_STAGES,), "retarget": (CONTACT_REFS, POSTURE_HINTS)}  # files read, per upstream stage
RAW_INPUTS = ("scene.yaml",)
PARAM_SECTIONS = ("postures", "model")


def build_scene(ctx):
    from stages.postures.sequence import PostureScene

    robot = load_robot(ctx.section("model"))
    robot_scene = ctx.scene["robot"]
    return PostureScene(robot, ctx.params, ctx.section("model"), tuple(robot_scene["obstacle"]["size"]),
                        float(robot_scene["start_distance"]))


def run(ctx) -> dict:
    import schemas.postures as S
    import schemas.retarget as R
    from stages.postures.artifacts import postures_table, write_mcap
    from stages.postures.sequence import solve_sequence, contact_stage_plans

    scene = build_scene(ctx)
    contact_stages = pd.read_parquet(ctx.upstream_file("contacts", CONTACT_STAGES))
    refs = pd.read_parquet(ctx.upstream_file("retarget", R.CONTACT_REFS))
    hints = pd.read_parquet(ctx.upstream_file("retarget", R.POSTURE_HINTS))
    if contact_stages.empty:
        raise StageError(f"contacts/{CONTACT_STAGES} holds no contact stage", stage="postures")
    plans = contact_stage_plans(scene.robot, contact_stages, refs, hints)
    results, advance, attempts = solve_sequence(scene, plans)
    tried = [{"foot_advance_m": a, "contact_stage": f.stage, "binding": f.report.binding, "excess": f.report.excess}
             for a, f in attempts]
    table = postures_table(scene.robot, results)
    ctx.write_parquet(table, S.POSTURES, foot_advance_m=advance, attempts=tried)
    write_mcap(ctx.out_dir / S.MCAP, scene.robot, results, scene.obstacle_size,
               float(ctx.params["mcap_force_scale_m_per_n"]), metadata={"stage": "postures", "demo": ctx.demo})
    return {"contact_stages": len(results), "foot_advance_m": advance, "attempts": tried,
            "min_margin_n": round(float(min(r.report.stability.margin_n for r in results)), 3),
            "max_torque_ratio": round(float(max(r.report.stability.torque_ratio for r in results)), 4),
            "solves": int(sum(r.solves for r in results)),
            "stage_wall_s": [round(r.wall_s, 3) for r in results]}
