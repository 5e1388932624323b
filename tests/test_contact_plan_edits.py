"""The edit operators of the robot's contact plan, on small hand-made sequences (no solver)."""

from __future__ import annotations

import pandas as pd
import pytest

from stages.postures.contact_plan import (DEMONSTRATED, INSERTED, MERGED, MODE_CHANGED, REORDERED, SUPPORTED,
                                          RobotStage, add_support, demonstrated_plan, departures, drop_stage,
                                          keep_support, make_before_break, releases, set_mode, split_changes,
                                          transient_stages)

SURFACE = {"LFoot": "floor", "RFoot": "floor", "LHand": "obstacle_top", "RHand": "obstacle_top",
           "LElbow": "obstacle_top", "RElbow": "obstacle_top", "LKnee": "obstacle_top", "RKnee": "obstacle_top"}


def sequence(*sets, durations=None) -> tuple[RobotStage, ...]:
    """A demonstrated plan from contact sets ("LFoot RFoot", ...), 1 s per stage unless given."""
    rows, t = [], 0.0
    for k, text in enumerate(sets):
        links = text.split()
        length = durations[k] if durations else 1.0
        rows.append({"contact_stage": k, "t_start": t, "t_end": t + length, "contacts": links,
                     "surfaces": [SURFACE[l] for l in links]})
        t += length
    return demonstrated_plan(pd.DataFrame(rows))


def sets(plan) -> list[str]:
    return [" ".join(s.contacts) for s in plan]


CLASSIC = ("LFoot RFoot", "LFoot RFoot LHand", "LFoot RFoot LHand RHand", "RFoot LHand RHand",
           "RFoot LHand RHand LKnee", "LHand RHand LKnee", "LHand RHand LKnee RKnee")


def test_the_demonstrated_plan_is_the_literal_sequence():
    plan = sequence(*CLASSIC)
    assert sets(plan) == list(CLASSIC)
    assert all(s.origin == DEMONSTRATED and s.sources == (k,) and s.hint_stage == k for k, s in enumerate(plan))
    assert departures(plan) == 0
    assert releases(plan, 3) == "LFoot" and releases(plan, 4) is None


def test_split_changes_places_before_it_releases():
    # a detector that sees the knee land in the same sample the foot lifts: -LF +LK at once
    plan = sequence("LFoot RFoot LHand RHand", "RFoot LHand RHand LKnee")
    split = split_changes(plan)
    assert sets(split) == ["LFoot RFoot LHand RHand", "LFoot RFoot LHand RHand LKnee", "RFoot LHand RHand LKnee"]
    assert split[1].origin == INSERTED and split[1].hint_stage == 1 and "-LFoot" in split[1].reason
    assert split[2] is plan[1]
    assert split_changes(sequence(*CLASSIC)) == sequence(*CLASSIC)   # one change per transition: unchanged


def test_make_before_break_moves_the_release_after_the_next_placement():
    plan = sequence(*CLASSIC)
    edited = make_before_break(plan, 3, "C3 stability short by 12 N")
    assert sets(edited) == ["LFoot RFoot", "LFoot RFoot LHand", "LFoot RFoot LHand RHand",
                            "LFoot RFoot LHand RHand LKnee", "RFoot LHand RHand LKnee", "LHand RHand LKnee",
                            "LHand RHand LKnee RKnee"]
    assert edited[3].origin == REORDERED and edited[3].hint_stage == 4 and edited[3].reason == "C3 stability short by 12 N"
    assert edited[4].sources == (3, 4)           # the release stands for the demonstrated release and placement
    assert make_before_break(plan, 4, "") is None   # C4 places a contact: no release to move
    assert len(edited) == len(plan)


def test_keep_support_holds_the_released_foot_through_two_placements():
    plan = sequence(*CLASSIC)
    edited = keep_support(plan, 3, "why")
    # LFoot stays through +LK, -RF and +RK, and is released last
    assert sets(edited)[3:] == ["LFoot RFoot LHand RHand LKnee", "LFoot LHand RHand LKnee",
                                "LFoot LHand RHand LKnee RKnee", "LHand RHand LKnee RKnee"]
    assert keep_support(plan, 5, "why") is None    # after -RF at C5 only one placement follows


def test_drop_stage_merges_a_transient_stage_and_keeps_the_goal():
    # release before place: the foot leaves 0.3 s before the knee lands
    plan = sequence(*CLASSIC, durations=[3, 3, 3, 0.3, 2, 0.3, 2])
    assert transient_stages(plan, 0.5) == [3, 5]
    edited = drop_stage(plan, 3, "transient")
    assert sets(edited) == ["LFoot RFoot", "LFoot RFoot LHand", "LFoot RFoot LHand RHand",
                            "LFoot RFoot LHand RHand LKnee", "RFoot LHand RHand LKnee", "LHand RHand LKnee",
                            "LHand RHand LKnee RKnee"]
    assert edited[4].origin == MERGED and edited[4].sources == (3, 4)
    assert edited[-1].contacts == plan[-1].contacts
    assert drop_stage(plan, 0, "") is None and drop_stage(plan, len(plan) - 1, "") is None


def test_add_support_puts_a_forearm_down_and_keeps_it():
    plan = sequence(*CLASSIC)
    edited = add_support(plan, 3, "LElbow", "obstacle_top", "C3 stability short by 5 N")
    assert sets(edited)[3:] == ["LFoot RFoot LHand RHand LElbow", "RFoot LHand RHand LElbow",
                                "RFoot LHand RHand LElbow LKnee", "LHand RHand LElbow LKnee",
                                "LHand RHand LElbow LKnee RKnee"]
    assert edited[3].origin == INSERTED and edited[3].sources == () and edited[3].surface("LElbow") == "obstacle_top"
    assert all(s.origin == SUPPORTED for s in edited[4:])
    assert add_support(plan, 0, "LElbow", "obstacle_top", "") is None
    assert add_support(plan, 3, "LHand", "obstacle_top", "") is None   # already down


def test_add_support_merges_where_the_demonstration_places_it_anyway():
    plan = sequence("LFoot RFoot", "LFoot RFoot LHand", "LFoot RFoot LHand RHand",
                    "LFoot RFoot LHand RHand LElbow")
    edited = add_support(plan, 2, "LElbow", "obstacle_top", "why")
    assert sets(edited) == ["LFoot RFoot", "LFoot RFoot LHand", "LFoot RFoot LHand LElbow",
                            "LFoot RFoot LHand RHand LElbow"]
    assert edited[-1].sources == (2, 3)


@pytest.mark.parametrize("k", range(1, 6))
def test_every_edit_keeps_one_change_per_transition(k):
    plan = sequence(*CLASSIC)
    for edited in (make_before_break(plan, k, ""), keep_support(plan, k, ""), drop_stage(plan, k, ""),
                   add_support(plan, k, "RElbow", "obstacle_top", "")):
        if edited is None:
            continue
        for before, after in zip(edited, edited[1:]):
            assert len(set(before.contacts) ^ set(after.contacts)) == 1, sets(edited)
        assert edited[0].contacts == plan[0].contacts


def test_a_release_placed_again_later_is_held_throughout():
    # a hovering elbow: released, a knee placed, then the elbow down again -> the elbow simply stays
    plan = sequence("LFoot RFoot LHand RHand RElbow", "LFoot RFoot LHand RHand", "LFoot RFoot LHand RHand LKnee",
                    "LFoot RFoot LHand RHand RElbow LKnee", "RFoot LHand RHand RElbow LKnee")
    for edited in (make_before_break(plan, 1, "why"), keep_support(plan, 1, "why")):
        assert sets(edited) == ["LFoot RFoot LHand RHand RElbow", "LFoot RFoot LHand RHand RElbow LKnee",
                                "RFoot LHand RHand RElbow LKnee"]
        assert edited[1].origin == REORDERED and edited[1].sources == (2, 1, 3)


def test_set_mode_puts_a_knee_on_the_edge_while_it_stays_down():
    plan = sequence(*CLASSIC)
    edited = set_mode(plan, 4, "LKnee", "knee_on_edge", "C4 reach short by 0.05 m")
    assert [s.mode("LKnee") for s in edited[4:]] == ["knee_on_edge"] * 3
    assert edited[3].modes == () and edited[4].origin == MODE_CHANGED
    assert edited[6].mode("RKnee") == "shin_on_top" and edited[0].mode("LFoot") == "sole_flat"
    assert sets(edited) == sets(plan)
    assert set_mode(plan, 5, "LKnee", "knee_on_edge", "") is None        # C5 does not place it
    assert set_mode(plan, 4, "LKnee", "palm", "") is None                # not a knee's mode
    assert set_mode(edited, 4, "LKnee", "knee_on_edge", "") is None      # already so
    # the mode goes with the link: released, it is forgotten
    released = make_before_break(edited, 5, "why")
    assert [s.mode("LKnee") for s in released[4:]] == ["knee_on_edge"] * 3


KNEES_FIRST = ("LFoot RFoot", "LFoot RFoot LHand", "LFoot RFoot LHand RHand", "RFoot LHand RHand",
               "RFoot LHand RHand LKnee", "LHand RHand LKnee", "LHand RHand LKnee RKnee",
               "LHand RHand LElbow LKnee RKnee", "LHand RHand LElbow RElbow LKnee RKnee")


@pytest.mark.parametrize("progress_weight", [1.5, 0.0])
def test_the_search_repairs_a_plan_that_failed_near_its_goal_first(progress_weight):
    """knees-first's rejections as the sequence solver gives them (no solver here): the literal plan fails at C4
    (the release of the right foot), moving that release after the right knee fails at C5, the left knee on the
    edge fails at C8 (a forearm out of reach), both knees on the edge hold.  By cost alone, C4's other repairs
    come before the repair at C8."""
    from types import SimpleNamespace

    from mcplan.config import load_config
    from stages.postures.search import ContactPlanner, Rejection

    params = {**load_config(None, [])["postures"]["contact_plan"], "progress_weight": progress_weight,
              "max_candidates": 4}
    planner = ContactPlanner(None, {}, {}, params, ["RFoot"])
    tried = []

    def evaluate(plan, first_advance=0.0, progress=None):
        edges = {link for s in plan for link, mode in s.modes if mode == "knee_on_edge"}
        own_foot = any({"RFoot", "RKnee"} <= set(s.contacts) for s in plan)
        tried.append(", ".join(f"{s.origin} {' '.join(s.contacts)}" for s in plan if s.origin != DEMONSTRATED))
        if edges == {"LKnee", "RKnee"}:
            return [SimpleNamespace(report=SimpleNamespace(stability=SimpleNamespace(margin_n=12.6)))], 0.08, []
        if edges == {"LKnee"}:
            return Rejection(8, "reach", 0.0676, "m: RElbow ends 72.6 mm from its target", False, 0.08)
        if own_foot:
            return Rejection(5, "reach", 0.124, "m: RKnee ends 129.0 mm from its target", False, 0.0)
        return Rejection(4, "stability", 59.5, "N: stability margin on LHand, RHand, LKnee", True, 0.0)

    planner.evaluate = evaluate
    if progress_weight:
        found = planner.search(sequence(*KNEES_FIRST))
        assert [(e.operator, e.links) for e in found.edits] == [("knee_on_edge", ("LKnee",)),
                                                                 ("knee_on_edge", ("RKnee",))]
        assert found.candidates == 4 and found.cost == 2.0
        assert found.edits[1].reason == "C8 reach short by 0.0676 m: RElbow ends 72.6 mm from its target"
    else:
        with pytest.raises(Exception, match="best of 4 candidates"):
            planner.search(sequence(*KNEES_FIRST))
        assert tried[3].startswith("reordered")          # the fourth plan keeps the right foot longer (C4 again)
    assert len(tried) == 4
