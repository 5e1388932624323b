"""The Prefect flow around the stages: one task per stage, content caching across runs.

One Prefect test harness serves the whole session (it takes ~15 s to start);
stage logic itself is tested without Prefect elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mcplan.artifacts import read_manifest
from schemas.contacts import CONTACT_STAGES

DEMO = Path(__file__).resolve().parents[1] / "data" / "raw" / "table_climb_small"
pytestmark = pytest.mark.slow  # Prefect flows over the sample demo


@pytest.fixture(scope="session")
def prefect_harness():
    from flows.env import configure_prefect_env

    configure_prefect_env(quiet=True)
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield


def test_flow_runs_each_stage_once_then_reuses_it(prefect_harness, tmp_path):
    from flows.pipeline import demo_flow

    stages = ["ingest", "contacts"]
    first = demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=stages)
    assert [(r["name"], r["status"]) for r in first] == [("ingest", "ran"), ("contacts", "ran")]
    digests = {name: read_manifest(tmp_path / name)["outputs"] for name in stages}

    second = demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=stages)
    assert [r["status"] for r in second] == ["cached", "cached"]

    # a contacts parameter re-runs contacts only; its artifacts are the same bytes when the result is the same
    third = demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=stages,
                      sets=["contacts.mcap_rate_hz=20"])
    assert [r["status"] for r in third] == ["cached", "ran"]
    assert read_manifest(tmp_path / "ingest")["outputs"] == digests["ingest"]
    assert read_manifest(tmp_path / "contacts")["outputs"][CONTACT_STAGES] == digests["contacts"][CONTACT_STAGES]


def test_a_postures_parameter_reruns_postures_and_nothing_before(prefect_harness, tmp_path):
    from flows.pipeline import demo_flow

    stages = ["ingest", "contacts", "retarget", "postures"]
    first = demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=stages)
    assert [r["status"] for r in first] == ["ran"] * 4
    second = demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=stages,
                       sets=["postures.mcap_force_scale_m_per_n=0.004"])
    assert [r["status"] for r in second] == ["cached", "cached", "cached", "ran"]
    manifest = read_manifest(tmp_path / "robot_h0.250" / "postures")
    assert manifest["params"]["postures"]["mcap_force_scale_m_per_n"] == 0.004

    # a parameter of contacts.mcap only: contacts re-runs, and what it feeds on is the same bytes, so nothing after
    contacts_before = read_manifest(tmp_path / "contacts")["outputs"]
    third = demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=stages,
                      sets=["postures.mcap_force_scale_m_per_n=0.004", "contacts.mcap_sphere_radius_m=0.05"])
    assert [r["status"] for r in third] == ["cached", "ran", "cached", "cached"]
    contacts_after = read_manifest(tmp_path / "contacts")["outputs"]
    assert contacts_after["contacts.mcap"] != contacts_before["contacts.mcap"]
    assert {k: v for k, v in contacts_after.items() if k.endswith(".parquet")} == \
        {k: v for k, v in contacts_before.items() if k.endswith(".parquet")}


def test_flow_bad_override_fails_with_the_projects_error(prefect_harness, tmp_path):
    from flows.pipeline import demo_flow
    from mcplan.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown parameter"):
        demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=["ingest"], sets=["ingest.nope=1"])


def test_inspect_prints_the_priority_table_of_a_contacts_folder(prefect_harness, tmp_path):
    from flows.pipeline import demo_flow
    from mcplan.commands.inspect import inspect_path

    demo_flow(demo_dir=str(DEMO), out_root=str(tmp_path), stages=["ingest", "contacts"])
    text = inspect_path(tmp_path / "contacts")
    assert "status: ok" in text
    # the last transition of the sample: +RKnee with the knee-and-elbow supports high, the right knee low
    import re

    last = [line for line in text.splitlines() if line.startswith("C8")][0]
    fields = re.split(r"\s{2,}", last.strip())
    assert fields[3] == "+RK"
    assert fields[6:9] == ["LK", "LE RE LK", "RK"]  # reference link, high, low
    overview = inspect_path(tmp_path)
    assert overview.count("stage: ") == 2
