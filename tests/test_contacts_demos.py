"""Acceptance of the contacts stage on the committed sample demos, against their ground truth (truth/)."""

import copy
import csv
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from helpers.contacts import EXPECTED
from mcplan.config import load_config
from mcplan.errors import StageError
from stages.runner import run_stage

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
DEMOS = ("table_climb", "table_climb_small")
BOUNDARY_TOLERANCE_S = 0.060


def demo_dir(name: str) -> Path:
    return RAW / name


def truth_stages(folder: Path) -> list[dict]:
    with open(folder / "truth" / "stages.csv", newline="") as fh:
        return [{"t_start": float(r["t_start"]), "contacts": set(filter(None, r["contacts"].split(";")))}
                for r in csv.DictReader(fh)]


def run_contacts(folder: Path, out: Path, ingest_dir: Path, config=None):
    """Contacts on ``folder`` into ``out``, reading an ingest result already made (ingest runs once per demo)."""
    if not (out / "ingest").exists():
        shutil.copytree(ingest_dir, out / "ingest")
    return run_stage("contacts", folder, out_root=out, config=config)


@pytest.fixture(scope="module")
def ingested(tmp_path_factory):
    """demo name -> its ingest folder, made on first use."""
    made = {}

    def get(name: str) -> Path:
        if name not in made:
            out = tmp_path_factory.mktemp(f"ingest_{name}")
            made[name] = run_stage("ingest", demo_dir(name), out_root=out).stage_dir
        return made[name]
    return get


@pytest.fixture(scope="module", params=DEMOS)
def demo(request, ingested, tmp_path_factory):
    folder = demo_dir(request.param)
    outcome = run_contacts(folder, tmp_path_factory.mktemp(f"contacts_{request.param}"), ingested(request.param))
    stages = pd.read_parquet(outcome.stage_dir / "contact_stages.parquet")
    points = pd.read_parquet(outcome.stage_dir / "contact_points.parquet")
    return folder, stages, points


def test_nine_stages_with_the_true_contact_sets_and_boundaries(demo):
    folder, stages, _points = demo
    truth = truth_stages(folder)
    assert len(stages) == len(truth) == 9
    assert [set(c) for c in stages["contacts"]] == [t["contacts"] for t in truth]
    errors = stages["t_start"].to_numpy()[1:] - [t["t_start"] for t in truth[1:]]
    assert np.all(np.abs(errors) <= BOUNDARY_TOLERANCE_S), np.round(errors * 1000)


def test_support_reference_and_priorities_follow_the_rule(demo):
    _folder, stages, _points = demo
    for i, (support, added, removed, ref, high, low) in enumerate(EXPECTED):
        row = stages.iloc[i]
        assert set(row["support"]) == support and set(row["added"]) == added and set(row["removed"]) == removed
        assert row["reference_link"] == ref and set(row["high"]) == high and set(row["low"]) == low
    weights = dict(zip(stages.iloc[8]["contacts"], stages.iloc[8]["weights"]))
    assert weights["LHand"] == pytest.approx(0.1) and weights["LElbow"] == 1.0


def test_contact_points_near_the_true_ones(demo):
    folder, _stages, points = demo
    # the synthetic truth keeps its own column name for the contact stage
    truth = pd.read_csv(folder / "truth" / "contact_points.csv").rename(columns={"stage": "contact_stage"})
    merged = points.merge(truth, on=["contact_stage", "link"], suffixes=("", "_true"))
    assert len(merged) == len(truth)
    assert (merged["surface"] == merged["surface_true"]).all()
    error = np.linalg.norm(merged[["x", "y", "z"]].to_numpy() - merged[["x_true", "y_true", "z_true"]].to_numpy(),
                           axis=1)
    assert error.max() < 0.01, merged.assign(error=error)[["contact_stage", "link", "error"]].sort_values("error").tail()


def _linked_copy(folder: Path, dest: Path) -> Path:
    dest.mkdir()
    for item in folder.iterdir():
        if item.is_file():
            (dest / item.name).symlink_to(item.resolve())
    return dest


def test_tags_force_a_different_sequence(tmp_path, ingested):
    source = demo_dir("table_climb")
    folder = _linked_copy(source, tmp_path / "table_climb_tagged")
    truth = truth_stages(source)
    t_rhand, t_lhand = truth[2]["t_start"], truth[1]["t_start"]
    # the right hand declared on the table before the left one: +RHand, then +LHand
    (folder / "tags.csv").write_text("t_start,t_end,link,state,surface\n"
                                     f"{t_lhand - 0.5:.3f},{t_rhand + 0.2:.3f},RHand,contact,obstacle_top\n"
                                     f"0,{t_rhand - 0.3:.3f},LHand,free,\n")
    outcome = run_contacts(folder, tmp_path / "out", ingested("table_climb"))
    assert outcome.manifest["summary"]["tagged"]
    stages = pd.read_parquet(outcome.stage_dir / "contact_stages.parquet")
    assert [list(a) for a in stages["added"][:3]] == [[], ["RHand"], ["LHand"]]
    assert stages["t_start"][1] == pytest.approx(t_lhand - 0.5, abs=0.02)


def test_tags_holding_every_link_still_give_one_stage(tmp_path, ingested):
    folder = _linked_copy(demo_dir("table_climb"), tmp_path / "table_climb_still")
    rows = ["t_start,t_end,link,state,surface", "0,1000,LFoot,contact,floor", "0,1000,RFoot,contact,floor"]
    rows += [f"0,1000,{link},free," for link in ("LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee")]
    (folder / "tags.csv").write_text("\n".join(rows) + "\n")
    outcome = run_contacts(folder, tmp_path / "out", ingested("table_climb"))
    stages = pd.read_parquet(outcome.stage_dir / "contact_stages.parquet")
    assert len(stages) == 1 and set(stages["contacts"][0]) == {"LFoot", "RFoot"}


def test_link_neither_recording_covers_is_named(tmp_path, ingested):
    source = demo_dir("table_climb")
    folder = _linked_copy(source, tmp_path / "table_climb_no_rknee")
    scene = yaml.safe_load((source / "scene.yaml").read_text())
    scene["human"].setdefault("skin_markers", {})["RKnee"] = "RKneeCap"      # a marker the export does not have
    (folder / "scene.yaml").unlink()
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene))
    config = copy.deepcopy(load_config())
    config["contacts"]["link_points"]["RKnee"]["segment"] = "RightShin"       # a segment the MVNX does not have
    with pytest.raises(StageError, match="RKnee"):
        run_contacts(folder, tmp_path / "out", ingested("table_climb"), config=config)
    assert not (tmp_path / "out" / "contacts").exists()
