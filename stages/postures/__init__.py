"""Stage postures: one optimised whole-body posture per contact stage.

Reads contacts/contact_stages.parquet (contact sets, supports, reference links,
soft weights) and retarget/contact_refs.parquet + posture_hints.parquet (the
scaled demonstrated contact points and the per-stage joint hints); writes
contact_plan.parquet (the robot's contact stages: the demonstrated sequence
edited until COMAN holds every stage, each edit with its reason),
postures.parquet and postures.mcap (schemas/postures.py).

    geometry.py     surfaces of the robot scene, collision model, contact points for the stability LP
    formulation.py  a stage as priority levels of stages.ik tasks, and its solve loop
    evaluate.py     the checks a posture must pass, and the binding one when it fails
    placement.py    contact placement: pattern search of new targets for the stability margin
    contact_plan.py the robot's contact plan: the demonstrated stages and the edit operators on them
    search.py       the best-first search over those edits, judged by the sequence solver
    sequence.py     the contact stages in order, supports held, C0 foot look-ahead
    artifacts.py    the Parquet table and the MCAP recording

A stage that cannot be solved raises StageError naming the stage, the check
that binds and by how much; the runner then writes no artifact.
"""

from __future__ import annotations

import pandas as pd

from mcplan.artifacts import parquet_metadata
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
    from stages.postures.artifacts import contact_plan_table, postures_table, write_mcap
    from stages.postures.contact_plan import demonstrated_plan
    from stages.postures.search import ContactPlanner
    from stages.postures.sequence import contact_stage_plans

    scene = build_scene(ctx)
    contact_stages = pd.read_parquet(ctx.upstream_file("contacts", CONTACT_STAGES))
    refs = pd.read_parquet(ctx.upstream_file("retarget", R.CONTACT_REFS))
    hints = pd.read_parquet(ctx.upstream_file("retarget", R.POSTURE_HINTS))
    if contact_stages.empty:
        raise StageError(f"contacts/{CONTACT_STAGES} holds no contact stage", stage="postures")
    demonstrated = contact_stage_plans(scene.robot, contact_stages, refs, hints)
    # the contacts stage's reference-link rule, as it applied it (part of this stage's input digest)
    reference_order = parquet_metadata(ctx.upstream_file("contacts", CONTACT_STAGES)).get("reference_order")
    if not reference_order:
        raise StageError(f"contacts/{CONTACT_STAGES} names no reference_order: run the contacts stage again",
                         stage="postures")
    planner = ContactPlanner(scene, {p.stage: p.refs for p in demonstrated}, {p.stage: p.q_hint for p in demonstrated},
                             ctx.params["contact_plan"], reference_order)
    found = planner.search(demonstrated_plan(contact_stages))
    results = found.results
    tried = [{"foot_advance_m": a, "contact_stage": f.stage, "binding": f.report.binding, "excess": f.report.excess}
             for a, f in found.attempts]
    edits = [{"operator": e.operator, "stage": e.stage, "links": list(e.links), "reason": e.reason}
             for e in found.edits]
    ctx.write_parquet(contact_plan_table(found.plan), S.CONTACT_PLAN,
                      demonstrated=[list(p.contacts) for p in demonstrated], edits=edits,
                      candidates=found.candidates, cost=found.cost, score=found.score,
                      tried=[{"edits": lines, "outcome": outcome} for lines, outcome in found.log])
    ctx.write_parquet(postures_table(scene.robot, results), S.POSTURES, foot_advance_m=found.foot_advance,
                      attempts=tried)
    write_mcap(ctx.out_dir / S.MCAP, scene.robot, results, scene.obstacle_size,
               float(ctx.params["mcap_force_scale_m_per_n"]), metadata={"stage": "postures", "demo": ctx.demo})
    return {"contact_stages": len(results), "demonstrated_stages": len(demonstrated),
            "contact_plan": {"edits": [e.line() for e in found.edits], "candidates": found.candidates,
                             "cost": found.cost, "score": found.score},
            "foot_advance_m": found.foot_advance, "attempts": tried,
            "min_margin_n": round(float(min(r.report.stability.margin_n for r in results)), 3),
            "max_torque_ratio": round(float(max(r.report.stability.torque_ratio for r in results)), 4),
            "solves": int(sum(r.solves for r in results)),
            "stage_wall_s": [round(r.wall_s, 3) for r in results]}
