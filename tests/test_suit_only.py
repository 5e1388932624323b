"""A demonstration recorded with the suit alone, as MVNX or as BVH: the sample climb without its markers
runs through postures with the contact sequence of the full recording."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from helpers.bvh_from_mvnx import write_bvh_from_mvnx
from mcplan.config import PROJECT_ROOT
from schemas import contacts as C
from schemas import postures as P
from stages.runner import run_stage

pytestmark = pytest.mark.slow  # postures of the sample climb, twice

SAMPLE = PROJECT_ROOT / "data" / "raw" / "table_climb"
UP_TO_POSTURES = ("ingest", "contacts", "retarget", "postures")


def _sequence(contacts_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(contacts_dir / C.CONTACT_STAGES, columns=["contact_stage", "t_start", "added", "removed"])


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("suit_only")
    suit, bvh = root / "suit", root / "bvh"
    for folder in (suit, bvh):
        folder.mkdir()
        shutil.copy(SAMPLE / "scene.yaml", folder / "scene.yaml")
    shutil.copy(SAMPLE / "xsens.mvnx", suit / "xsens.mvnx")
    spread = write_bvh_from_mvnx(SAMPLE / "xsens.mvnx", bvh / "xsens.bvh")
    assert max(spread.values()) < 1e-5  # the MVN segments are rigid: the BVH offsets hold over the whole take
    out = {}
    for name, demo in (("suit", suit), ("bvh", bvh)):
        for stage in UP_TO_POSTURES:
            outcome = run_stage(stage, demo, out_root=root / f"out-{name}")
        out[name] = outcome.stage_dir.parents[1]
    for stage in ("ingest", "contacts"):
        outcome = run_stage(stage, SAMPLE, out_root=root / "out-full")
    out["full"] = outcome.stage_dir.parent
    return out


@pytest.mark.parametrize("take", ["suit", "bvh"])
def test_the_suit_alone_gives_the_contact_sequence_of_the_full_recording(runs, take):
    full, alone = _sequence(runs["full"] / "contacts"), _sequence(runs[take] / "contacts")
    assert [list(a) for a in alone["added"]] == [list(a) for a in full["added"]]
    assert [list(r) for r in alone["removed"]] == [list(r) for r in full["removed"]]
    assert (alone["t_start"] - full["t_start"]).abs().max() <= 0.03   # s: 10 ms measured


def test_a_bvh_take_and_its_mvnx_give_the_same_contact_stages_and_postures(runs):
    suit, bvh = _sequence(runs["suit"] / "contacts"), _sequence(runs["bvh"] / "contacts")
    assert (suit["t_start"] - bvh["t_start"]).abs().max() <= 0.011      # one 100 Hz frame at most
    postures = {k: pd.read_parquet(runs[k] / "robot_h0.250" / "postures" / P.POSTURES) for k in ("suit", "bvh")}
    for table in postures.values():
        assert len(table) == 9 and (table["status"] == "solved").all()
    joints = [c for c in postures["suit"].columns if c.endswith(("Sag", "Lat", "Yaw", "Elbj"))]
    assert (postures["suit"][joints] - postures["bvh"][joints]).abs().to_numpy().max() < 0.05  # rad
