"""The transitions stage on both sample demos at robot obstacle height 0.25 m (upstream stages run once per
demo through the runner): a continuous trajectory through all 9 stages, every check redone from the
artifact (FCL, forward kinematics, the stability measure; every 4th sample and every phase boundary,
stability every 8th), or a clear failure naming the transition and the phase.

The upstream stages belong to other parts of the pipeline: when one of them fails on a demo, the demo is
skipped with its error.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from mcplan.config import load_config
from mcplan.errors import McplanError, StageError
from models import load_robot
from stages.runner import run_stage
from test_transitions import verify_timing, verify_trajectory

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
DEMOS = ("table_climb", "table_climb_small")
HEIGHT = 0.25
UPSTREAM = ("ingest", "contacts", "retarget", "postures")


@pytest.fixture(scope="module")
def config():
    return load_config(None, ())


@pytest.fixture(scope="module")
def robot(config):
    return load_robot(config["model"])


@pytest.fixture(scope="module", params=DEMOS)
def planned(request, tmp_path_factory):
    """(demo name, the transitions outcome or the StageError it raised)."""
    folder = RAW / request.param
    if not (folder / "scene.yaml").is_file():
        pytest.skip(f"sample demo {request.param} is not in data/raw")
    out = tmp_path_factory.mktemp(f"transitions_{request.param}")
    for stage in UPSTREAM:
        try:
            run_stage(stage, folder, out_root=out, obstacle_height=HEIGHT)
        except McplanError as exc:
            pytest.skip(f"upstream stage {stage} fails on {request.param}: {exc}")
    try:
        return request.param, run_stage("transitions", folder, out_root=out, obstacle_height=HEIGHT)
    except StageError as exc:
        return request.param, exc


def test_a_continuous_trajectory_through_all_stages_or_a_clear_failure(planned, robot, config):
    demo, outcome = planned
    if isinstance(outcome, StageError):
        # a transition that cannot be made collision-free or stable names itself and its phase
        assert "transition C" in str(outcome) and "phase " in str(outcome)
        pytest.xfail(f"{demo}: {outcome}")
    folder = outcome.stage_dir
    trajectory = pd.read_parquet(folder / "trajectory.parquet")
    stage_contacts = pd.read_parquet(folder / "stage_contacts.parquet")
    assert sorted(set(trajectory["stage"])) == list(range(9))
    holds = trajectory[trajectory["phase"] == "hold"].groupby("stage").size()
    assert (holds >= 100).all() and len(holds) == 9
    verify_timing(trajectory, robot.joint_names, config)
    worst = verify_trajectory(robot, trajectory, stage_contacts, (0.8, 1.2, HEIGHT), config, step=4,
                              stability_step=8)
    summary = pd.read_parquet(folder / "transitions.parquet")
    assert len(summary) == 8 and summary["min_margin_n"].min() > 1.0
    assert worst["drift"] <= 0.002
