"""Every `mcplan synth --style` demonstration becomes a robot contact plan that holds COMAN at 0.25 m.

Short demos (as in test_synth_styles.py, seed 3) through ingest, contacts, retarget and postures with
config/defaults.yaml.  A style the robot cannot replay literally must be repaired by the contact-plan
search, and the plan it accepts must reach the demonstration's goal with one contact change per
transition and at least `postures.contact_plan.min_margin_n` in every stage.
"""

from __future__ import annotations

import pandas as pd
import pytest

from mcplan.cli import main
from mcplan.config import load_config
from mcplan.artifacts import parquet_metadata
from stages.runner import run_stage

from test_synth_styles import FAST, FAST_STYLE

pytestmark = pytest.mark.slow  # a demo through postures each, up to ~6 min (knees-first: 4 candidates)
CONFIG = load_config()
MIN_MARGIN_N = float(CONFIG["postures"]["contact_plan"]["min_margin_n"])

# style -> the edits of the plan the search accepts (operator, links), as measured with the defaults
EDITS = {
    "classic": [],
    "release-before-place": [],
    "lean-start": [],
    # a release onto two hands and one knee: the knee on the near top edge holds it
    "fists-and-knees": [("knee_on_edge", ("LKnee",))],
    # ... and with both knees on the top first, the forearms reach the top only when both knees are on the edge
    "knees-first": [("knee_on_edge", ("LKnee",)), ("knee_on_edge", ("RKnee",))],
}


@pytest.mark.parametrize("style", sorted(EDITS))
def test_every_style_becomes_a_plan_that_holds_at_0_25_m(tmp_path, style):
    demo = tmp_path / style
    assert main(["synth", "--out", str(demo), "--seed", "3", "--style", style, *FAST,
                 *FAST_STYLE.get(style, [])]) == 0
    out = tmp_path / "out"
    for stage in ("ingest", "contacts", "retarget", "postures"):
        outcome = run_stage(stage, demo, out_root=out, obstacle_height=0.25, config=CONFIG)
    folder = outcome.stage_dir
    plan = pd.read_parquet(folder / "contact_plan.parquet")
    postures = pd.read_parquet(folder / "postures.parquet")
    meta = parquet_metadata(folder / "contact_plan.parquet")
    demonstrated = [set(c) for c in meta["demonstrated"]]
    sets = [set(c) for c in plan["contacts"]]

    assert [(e["operator"], tuple(e["links"])) for e in meta["edits"]] == EDITS[style]
    assert all(any(ch.isdigit() for ch in e["reason"]) for e in meta["edits"])   # each with its number
    assert sets[0] == demonstrated[0] and sets[-1] == demonstrated[-1]           # the start and the goal kept
    assert all(len(a ^ b) == 1 for a, b in zip(sets, sets[1:]))                  # one change per transition
    assert [set(c) for c in postures["contacts"]] == sets
    assert postures["stability_margin_n"].min() >= MIN_MARGIN_N
