"""The contact-plan search on hand-edited demonstrations built from the sample's own upstream artifacts.

The sample table_climb's contact stages, references and posture hints are re-used to write
sequences a person may demonstrate and COMAN cannot replay literally; the search must find the
edit that makes them hold, and say why, with the postures stage's own solver as the judge.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from mcplan.config import load_config
from mcplan.errors import StageError
from models import load_robot
from schemas.contacts import CONTACT_STAGES
from schemas.retarget import CONTACT_REFS, POSTURE_HINTS
from stages.postures.contact_plan import REORDERED, RobotStage
from stages.postures.search import Candidate, ContactPlanner, Rejection, plan_signature
from stages.postures.sequence import PostureScene, contact_stage_plans

pytestmark = pytest.mark.slow  # the sample's upstream and several sequence solves
RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
CONFIG = load_config(None, [])


@pytest.fixture(scope="module")
def sample(pipeline):
    """(scene, demonstrated stage plans) of table_climb at 0.25 m."""
    retarget = pipeline.run("table_climb", "retarget", obstacle_height=0.25)
    contacts = pipeline.out_root("table_climb") / "contacts"
    robot = load_robot(CONFIG["model"])
    scene = PostureScene(robot, CONFIG["postures"], CONFIG["model"], (0.8, 1.2, 0.25), 0.22)
    stages = pd.read_parquet(contacts / CONTACT_STAGES)
    plans = contact_stage_plans(robot, stages, pd.read_parquet(retarget / CONTACT_REFS),
                                pd.read_parquet(retarget / POSTURE_HINTS))
    return scene, plans


def planner_for(scene, plans, order, params=None):
    """A planner over a demonstration whose stage k is the sample's stage order[k] with `drop` links left out:
    order = [(sample stage, links left out), ...]."""
    refs, hints, stages = {}, {}, []
    for k, (source, without) in enumerate(order):
        plan = plans[source]
        contacts = tuple(l for l in plan.contacts if l not in without)
        refs[k] = {l: plan.refs[l] for l in contacts}
        hints[k] = plan.q_hint
        stages.append(RobotStage(contacts, tuple((l, plan.surface_names[l]) for l in contacts), k, (k,),
                                 t_start=float(k), t_end=float(k + 1)))
    params = {**CONFIG["postures"]["contact_plan"], **(params or {})}
    return ContactPlanner(scene, refs, hints, params, CONFIG["contacts"]["reference_order"]), tuple(stages)


def test_both_feet_released_before_a_knee_lands_is_repaired_by_make_before_break(sample):
    scene, plans = sample
    # the sample's C0..C5, then the right foot released too (COMAN on its four arm contacts alone), then the
    # left knee, then the right knee
    planner, demo = planner_for(scene, plans, [(0, ()), (1, ()), (2, ()), (3, ()), (4, ()), (5, ()),
                                               (7, ("LKnee",)), (7, ()), (8, ())])
    rejection = planner.evaluate(demo)
    # the literal plan fails where it must shift its weight onto the arms alone, with the number
    assert isinstance(rejection, Rejection)
    assert (rejection.stage, rejection.binding, rejection.releasing) == (5, "stability", True)
    assert rejection.excess > 10.0
    assert "LHand, RHand, LElbow, RElbow (the supports the next transition keeps)" in rejection.detail
    repairs = {(operator, links): (k, plan) for operator, k, links, plan in
               planner.repairs(Candidate(0.0, 0, 0.0, demo, ()), rejection)}
    k, edited = repairs[("make_before_break", ("RFoot",))]
    assert k == 6
    # the release moved after the knee lands: the sample's own sequence, the one COMAN holds at 0.25 m
    assert [set(s.contacts) for s in edited] == [set(p.contacts) for p in plans]
    assert edited[6].origin == REORDERED and edited[7].sources == (6, 7)
    # dropping the arms-only stage gives the same sets, so the search would try that plan once
    assert plan_signature(repairs[("drop_stage", ("RFoot",))][1])[6][0] == edited[6].contacts


def test_the_literal_sample_is_its_own_plan(sample):
    scene, plans = sample
    planner, demo = planner_for(scene, plans, [(k, ()) for k in range(len(plans))])
    found = planner.search(demo)
    assert found.edits == () and found.candidates == 1 and found.cost == 0.0
    assert [s.contacts for s in found.plan] == [s.contacts for s in demo]
    margin = min(float(r.report.stability.margin_n) for r in found.results)
    assert found.score == pytest.approx(0.01 * margin, abs=1e-6)


def test_nothing_found_is_one_line_naming_the_stage_and_check(sample):
    scene, plans = sample
    # the arms-only stage at the end: the goal itself cannot be held, and it is never dropped
    planner, demo = planner_for(scene, plans, [(0, ()), (1, ()), (2, ()), (3, ()), (4, ()), (5, ()),
                                               (7, ("LKnee",))], params={"max_candidates": 3})
    with pytest.raises(StageError) as error:
        planner.search(demo)
    message = str(error.value)
    assert "\n" not in message
    # the arms-only goal: no placement follows its release, so only dropping that release is tried
    assert message.startswith("stage postures: no contact plan holds COMAN: best of 2 candidates (0 edits) "
                              "fails at C5 stability short by "), message
    assert "stability margin on LHand, RHand, LElbow, RElbow (the supports the next transition keeps)" in message
