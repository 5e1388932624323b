"""The contacts stage through the runner, on an ingest folder made of synthetic marker tracks."""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from helpers.contacts import TRUE_BOUNDARIES, climb_tracks
from mcplan.artifacts import parquet_metadata, sha256_file
from mcplan.config import load_config
from mcplan.mcap_io import read_messages, summarize_mcap
from mcplan.errors import StageError
from schemas import LINKS
from schemas.contacts import (CONTACT_POINTS_SCHEMA, CONTACT_STAGES, CONTACT_STAGES_SCHEMA, CONTACTS_SCHEMA,
                              TOPIC_CONTACT_STAGE, TOPIC_SCENE)
from schemas.ingest import marker_columns
from stages.contacts import format_contact_stage_table
from stages.runner import run_stage

SCENE = """human:
  body_height: 1.75
  obstacle: {size: [0.8, 3.8, 0.65]}
robot:
  obstacle: {size: [0.8, 1.2, 0.25]}
"""


def fake_ingest(out_root, drop=()):
    """An ingest folder holding only markers.parquet: one skin marker per link, 2 cm above its contact point."""
    t, tracks = climb_tracks(seed=3, gaps=[("RElbow", 7.5, 8.3)])
    params = load_config()["contacts"]["link_points"]
    columns = {"time_s": t, "optitrack_time_s": t, "frame": np.arange(len(t))}
    for link in LINKS:
        if link in drop:
            continue
        name = params[link]["markers"][0]
        x, y, z, valid, filled = marker_columns(name)
        pts = tracks[link].points
        columns.update({x: pts[:, 0], y: pts[:, 1], z: pts[:, 2], valid: ~np.isnan(pts[:, 0]),
                        filled: np.zeros(len(t), bool)})
    folder = out_root / "ingest"
    folder.mkdir(parents=True)
    pd.DataFrame(columns).to_parquet(folder / "markers.parquet")
    manifest = {"stage": "ingest", "status": "ok", "outputs": {"markers.parquet": sha256_file(folder / "markers.parquet")}}
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.fixture(scope="module")
def stage_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("contacts_stage")
    demo = root / "climb_demo"
    demo.mkdir()
    (demo / "scene.yaml").write_text(SCENE)
    out = root / "out"
    fake_ingest(out)
    return demo, out, run_stage("contacts", demo, out_root=out)


def test_artifacts_follow_their_schemas(stage_run):
    _demo, out, outcome = stage_run
    folder = out / "contacts"
    assert outcome.status == "ran" and outcome.stage_dir == folder
    assert set(outcome.manifest["outputs"]) == {"contacts.parquet", CONTACT_STAGES, "contact_points.parquet",
                                                "contacts.mcap"}
    for name, schema in (("contacts.parquet", CONTACTS_SCHEMA), (CONTACT_STAGES, CONTACT_STAGES_SCHEMA),
                         ("contact_points.parquet", CONTACT_POINTS_SCHEMA)):
        assert pq.read_schema(folder / name).remove_metadata().equals(schema), name
        assert parquet_metadata(folder / name)["stage"] == "contacts"
    assert outcome.manifest["summary"]["contact_stages"] == 9


def test_stage_table_from_the_files(stage_run):
    _demo, out, _outcome = stage_run
    stages = pd.read_parquet(out / "contacts" / CONTACT_STAGES)
    errors_ms = (stages["t_start"].to_numpy()[1:] - TRUE_BOUNDARIES) * 1000
    assert np.all(np.abs(errors_ms) <= 65), errors_ms
    assert [list(a) + [f"-{r}" for r in b] for a, b in zip(stages["added"], stages["removed"])] == [
        [], ["LHand"], ["RHand"], ["LElbow"], ["RElbow"], ["-LFoot"], ["LKnee"], ["-RFoot"], ["RKnee"]]
    text = format_contact_stage_table(stages)
    assert text.count("\n") == 10 and "C8" in text
    offsets = parquet_metadata(out / "contacts" / CONTACT_STAGES)["rest_offsets_m"]
    assert offsets["LKnee"] == pytest.approx(0.02, abs=0.003)


def test_mcap_shows_contacts_and_stages(stage_run):
    _demo, out, _outcome = stage_run
    path = out / "contacts" / "contacts.mcap"
    summary = summarize_mcap(path)
    assert summary["topics"][TOPIC_CONTACT_STAGE]["messages"] == 9
    assert summary["topics"][TOPIC_SCENE]["schema"] == "foxglove.SceneUpdate"
    texts = [m["entities"][0]["texts"][0]["text"] for _topic, _t, m in read_messages(path, TOPIC_CONTACT_STAGE)]
    assert texts[0].startswith("C0: LFoot RFoot") and "+RKnee" in texts[-1]
    # at 12 s every link but the feet is in contact: 6 red spheres
    late = [m for _topic, t, m in read_messages(path, TOPIC_SCENE) if 12.0 <= t < 12.05][0]
    reds = [s for s in late["entities"][0]["spheres"] if s["color"]["r"] > 0.8]
    assert len(reds) == 6


def test_second_run_is_a_cache_hit_with_identical_bytes(stage_run):
    demo, out, first = stage_run
    again = run_stage("contacts", demo, out_root=out)
    assert again.status == "cached"
    forced = run_stage("contacts", demo, out_root=out, force=True)
    assert forced.manifest["outputs"] == first.manifest["outputs"]


def test_link_without_any_recording_fails_naming_it(tmp_path):
    demo = tmp_path / "demo"
    demo.mkdir()
    (demo / "scene.yaml").write_text(SCENE)
    fake_ingest(tmp_path / "out", drop=("LKnee",))
    with pytest.raises(StageError, match="LKnee"):
        run_stage("contacts", demo, out_root=tmp_path / "out")
    assert not (tmp_path / "out" / "contacts").exists()
