"""Validate on a real (cut) sample demo: the planned motion passes in physics, the raw retargeted
demonstration played directly does not — the thesis's finding, as a negative control.

The demo is the corpus's 4-second cut of table_climb_small (stages C0 {feet} and C1 {feet, left hand}),
run through ingest, contacts, retarget, postures and transitions at robot obstacle height 0.25 m.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from helpers import corpus
from schemas import BASE_COLUMNS
from stages.runner import run_stage
from stages.validate import validate_plan
from stages.validate.plan_input import load_plan

pytestmark = pytest.mark.slow  # all five stages on a 4 s cut of the sample demo
OBSTACLE = (0.8, 1.2, 0.25)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    root = tmp_path_factory.mktemp("validate_demo")
    demo = corpus.short_demo(root / "demo")
    out = root / "out"
    for stage in ("ingest", "contacts", "retarget", "postures", "transitions"):
        run_stage(stage, demo, out_root=out, obstacle_height=OBSTACLE[2])
    return root, out, out / f"robot_h{OBSTACLE[2]:.3f}"


def _raw_replay(root, out, robot_dir, robot) -> pa.Table:
    """The retarget stage's joint trajectory as a plan: every sample labelled with its demonstrated stage and
    contact set, the base left at the planned start (the servos play the joints; the base is free)."""
    joints = pd.read_parquet(robot_dir / "retarget" / "coman_joints.parquet")
    stages = pd.read_parquet(out / "contacts" / "contact_stages.parquet")
    start = pd.read_parquet(robot_dir / "transitions" / "trajectory.parquet").iloc[0]
    t = joints["time_s"].to_numpy(float) - float(joints["time_s"].iloc[0])
    stage = np.searchsorted(stages["t_start"].to_numpy(float) - float(stages["t_start"].iloc[0]), t,
                            side="right") - 1
    n = len(t)
    columns = {"time_s": pa.array(t), "contact_stage": pa.array(stage.astype(np.int32)), "phase": pa.array(["hold"] * n),
               "contacts": pa.array([list(stages["contacts"].iloc[k]) for k in stage], pa.list_(pa.string())),
               "moving_link": pa.array([""] * n)}
    columns.update({name: pa.array(np.full(n, float(start[name]))) for name in BASE_COLUMNS})
    columns.update({name: pa.array(joints[name].to_numpy(float)) for name in robot.joint_names})
    return pa.table(columns)


def test_the_planned_reach_passes_and_the_raw_retargeted_demonstration_falls(planned, config, robot, tmp_path):
    root, out, robot_dir = planned
    stage_contacts = robot_dir / "transitions" / "stage_contacts.parquet"
    plan = load_plan(robot_dir / "transitions" / "trajectory.parquet", stage_contacts, robot.joint_names)
    validation, *_ = validate_plan(plan, config["validate"], config["model"], OBSTACLE)
    assert validation["verdict"] == "pass", validation["failed"]
    hand = next(c for c in validation["contact_stages"][1]["contacts"] if c["link"] == "LHand")
    assert hand["force_n"] > 1.0 and hand["distance_m"] < 0.02

    pq.write_table(_raw_replay(root, out, robot_dir, robot), tmp_path / "raw.parquet")
    raw = load_plan(tmp_path / "raw.parquet", stage_contacts, robot.joint_names)
    validation, *_ = validate_plan(raw, config["validate"], config["model"], OBSTACLE)
    assert validation["verdict"] == "fail"
    assert {"no_fall_base_position", "no_fall_base_angle"} <= set(validation["failed"])
    assert validation["criteria"]["no_fall_base_angle"]["value"] > 45.0  # it tips over, not just drifts
    assert validation["criteria"]["no_fall_base_position"]["detail"]["time_s"] < 2.0
