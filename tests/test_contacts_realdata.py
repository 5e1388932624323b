"""The contacts stage on a real skeleton: the SFU crawl's hand and knee rests against hand labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from mcplan.config import load_config
from schemas.ingest import segment_columns
from stages.contacts.detect import runs
from stages.contacts.tracks import xsens_candidates
from stages.runner import run_stage

ROOT = Path(__file__).resolve().parents[1]
SFU = ROOT.parent / "shared" / "realdata" / "bvh" / "sfu_0007_Crawling001.bvh"
LABELS = ROOT / "tests" / "fixtures" / "sfu_crawl_rests.csv"
TOLERANCE_S = 0.1


def _scene(folder: Path) -> None:
    scene = {"human": {"body_height": 1.73,
                       "obstacle": {"size": [0.8, 3.8, 0.65], "markers": ["TableCorner", "TableA", "TableB"],
                                    "corner_marker_position": [0.0, 1.9, 0.65]},
                       # 6 m from the crawl: the floor is the only surface it reaches
                       "xsens_to_obstacle": {"translation": [-6.0, 0.0, 0.0], "yaw_deg": 0.0}},
             "robot": {"obstacle": {"size": [0.8, 1.2, 0.25]}, "start_distance": 0.22}}
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene, sort_keys=False))


@pytest.fixture(scope="module")
def crawl_stage(tmp_path_factory):
    if not SFU.is_file():
        pytest.skip(f"{SFU} is not available")
    root = tmp_path_factory.mktemp("crawl")
    demo = root / "crawl"
    demo.mkdir()
    (demo / "demo.bvh").symlink_to(SFU)
    _scene(demo)
    config = load_config()   # the defaults, as for the synthetic samples
    run_stage("ingest", demo, out_root=root / "out", config=config)
    return run_stage("contacts", demo, out_root=root / "out", config=config)


@pytest.fixture(scope="module")
def crawl_contacts(crawl_stage):
    return pq.read_table(crawl_stage.stage_dir / "contacts.parquet").to_pandas()


@pytest.fixture(scope="module")
def crawl_summary(crawl_stage):
    return crawl_stage.manifest["summary"]


def _episodes(contacts: pd.DataFrame, link: str) -> list[tuple[float, float]]:
    rows = contacts[contacts.link == link]
    times, state = rows.time_s.to_numpy(), rows.in_contact.to_numpy()
    starts, stops, values = runs(state)
    return [(times[a], times[b - 1]) for a, b, v in zip(starts, stops, values) if v]


@pytest.mark.parametrize("link", ["LHand", "RHand", "LKnee", "RKnee"])
def test_sfu_crawl_rests_match_the_hand_labels(crawl_contacts, link):
    labels = pd.read_csv(LABELS, comment="#")
    expected = list(labels[labels.link == link][["t_on", "t_off"]].itertuples(index=False, name=None))
    found = _episodes(crawl_contacts, link)
    assert len(found) == len(expected), (found, expected)      # no spurious and no missed rest
    errors = np.abs(np.array(found) - np.array(expected))
    assert errors.max() <= TOLERANCE_S, (found, expected)
    on_floor = crawl_contacts[(crawl_contacts.link == link) & crawl_contacts.in_contact]
    assert set(on_floor.surface) == {"floor"}


def _segments(**positions) -> pd.DataFrame:
    columns = {}
    for name, xyz in positions.items():
        xyz = np.atleast_2d(xyz)
        values = np.column_stack([xyz, np.ones(len(xyz)), np.zeros((len(xyz), 3))])
        columns.update(dict(zip(segment_columns(name), values.T)))
    return pd.DataFrame(columns)


def test_the_knee_candidate_is_the_lowest_end_of_the_upper_shin_less_the_skin():
    spec = {"segment": "LeftLowerLeg", "candidates": {"knee": {"along": "LeftFoot", "at": 0.0, "radius_m": 0.05},
                                                      "shin": {"along": "LeftFoot", "at": 0.35, "radius_m": 0.05}}}
    kneeling = _segments(LeftLowerLeg=[[0.0, 0, 0.12], [0.0, 0, 0.50]], LeftFoot=[[-0.4, 0, 0.02], [0.0, 0, 0.08]])
    points, _rot, _speed, which = xsens_candidates(kneeling, spec, 1.75)
    # kneeling: the shin slopes down to the ankle, its upper third's end is lowest; standing: the knee end
    np.testing.assert_allclose(points[0], [-0.14, 0, 0.12 - 0.35 * 0.10 - 0.05])
    np.testing.assert_allclose(points[1], [0.0, 0, 0.50 - 0.35 * 0.42 - 0.05])
    assert list(which) == ["shin", "shin"]
    assert points[1, 2] > 0.25                 # a standing leg's shin stays well off the floor


def test_a_candidate_on_a_missing_segment_is_left_out():
    spec = {"segment": "LeftHand", "candidates": {"palm": [0.0, 0.04, -0.006], "toe": {"along": "LeftToe"}}}
    points, _rot, _speed, which = xsens_candidates(_segments(LeftHand=[[0.0, 0, 0.5]]), spec, 1.75)
    assert list(which) == ["palm"] and points[0, 2] == pytest.approx(0.5 - 0.006 * 1.75)


def test_sfu_crawl_summary_names_the_touching_candidates(crawl_summary):
    links = crawl_summary["links"]
    assert links["LKnee"]["candidate"] in ("knee", "shin") and links["RKnee"]["candidate"] in ("knee", "shin")
    assert links["LHand"]["candidate"] in ("palm", "knuckles", "wrist")
    for link in ("LHand", "RHand", "LKnee", "RKnee"):
        heights = links[link]["rest_heights_m"]
        assert heights and all(abs(h) <= 0.12 for h in heights), (link, heights)


def test_a_null_candidate_is_switched_off_and_a_lone_point_is_the_one_candidate():
    segments = _segments(LeftHand=[[0.0, 0, 0.5]])
    spec = {"segment": "LeftHand", "point": [0.0, 0.0, -0.1], "candidates": {"palm": [0.0, 0.04, -0.006],
                                                                             "wrist": None}}
    assert list(xsens_candidates(segments, spec, 1.0)[3]) == ["palm"]
    lone = xsens_candidates(segments, {"segment": "LeftHand", "point": [0.0, 0.0, -0.1], "candidates": None}, 1.0)
    assert list(lone[3]) == ["point"] and lone[0][0, 2] == pytest.approx(0.4)


def test_sfu_crawl_stage_boundaries_of_hands_and_knees_are_labelled_ones(crawl_stage):
    """Every contact stage that adds or removes a hand or knee starts within 100 ms of that link's label."""
    labels = pd.read_csv(LABELS, comment="#")
    stages = pq.read_table(crawl_stage.stage_dir / "contact_stages.parquet").to_pandas()
    checked = 0
    for _, stage in stages.iloc[1:].iterrows():
        for link, column in [(x, "t_on") for x in stage["added"]] + [(x, "t_off") for x in stage["removed"]]:
            if link in labels.link.values:
                assert np.abs(labels[labels.link == link][column] - stage["t_start"]).min() <= TOLERANCE_S
                checked += 1
    # every label boundary but the take's end (13.117 s) starts or ends a contact stage
    assert checked == 2 * len(labels) - (labels.t_off >= 13.1).sum()
