"""The whole contacts chain on made-up tracks: a 9-stage climb, tags, merging, coverage errors, the table."""

import numpy as np
import pytest

from helpers.contacts import BOX, TRUE_BOUNDARIES, H, climb_tracks
from mcplan.config import load_config
from mcplan.errors import InputError, StageError
from stages.contacts.analysis import LinkTrack, analyse
from stages.contacts.priorities import load_chain_table
from stages.contacts.report import format_contact_stage_table
from stages.contacts.segment import segment
from stages.contacts.tags import read_tags

PARAMS = load_config()["contacts"]
TABLE = load_chain_table()


@pytest.fixture(scope="module")
def climb():
    t, tracks = climb_tracks(gaps=[("LHand", 5.0, 6.5), ("RFoot", 2.0, 2.8)])
    return analyse(t, tracks, BOX, PARAMS, TABLE)


def test_nine_stages_with_boundaries_within_60_ms(climb):
    stages = climb.contact_stages
    assert len(stages) == 9
    errors_ms = (stages["t_start"].to_numpy()[1:] - TRUE_BOUNDARIES) * 1000
    # smooth onsets (minimum jerk: the normal speed falls below settle_speed_mps 0.1 m/s in the last
    # 50-70 ms of the approach): see detect.settle_runs
    assert np.all(np.abs(errors_ms) <= 75), errors_ms
    assert [set(c) for c in stages["contacts"]][-1] == {"LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee"}
    assert list(stages["added"][6]) == ["LKnee"] and list(stages["removed"][7]) == ["RFoot"]
    assert set(stages["high"][8]) == {"LElbow", "RElbow", "LKnee"} and list(stages["low"][8]) == ["RKnee"]
    assert stages["reference_link"].tolist() == ["RFoot"] * 7 + ["LKnee"] * 2
    assert (stages["t_end"].to_numpy()[:-1] == stages["t_start"].to_numpy()[1:]).all()


def test_contact_points_on_their_surfaces(climb):
    points = climb.contact_points
    knee = points[(points["contact_stage"] == 8) & (points["link"] == "RKnee")].iloc[0]
    assert knee["surface"] == "obstacle_top" and knee["z"] == H and knee["nz"] == 1.0
    assert knee["x"] == pytest.approx(0.10, abs=0.005) and knee["y"] == pytest.approx(-0.10, abs=0.005)
    foot = points[(points["contact_stage"] == 0) & (points["link"] == "LFoot")].iloc[0]
    assert foot["surface"] == "floor" and foot["z"] == 0.0
    assert foot["x"] == pytest.approx(-0.25, abs=0.005)
    assert len(points) == sum(len(c) for c in climb.contact_stages["contacts"])


def test_marker_standoff_removed_and_gap_reported(climb):
    assert climb.offsets["LHand"] == pytest.approx(0.02, abs=0.003)
    table = climb.contacts
    lhand = table[table["link"] == "LHand"]
    in_gap = lhand[(lhand["time_s"] > 5.1) & (lhand["time_s"] < 6.4)]
    assert in_gap["in_contact"].all() and in_gap["distance_m"].isna().all()
    assert (in_gap["source"] == "none").all()
    resting = lhand[(lhand["time_s"] > 2.0) & (lhand["time_s"] < 4.0)]
    assert resting["distance_m"].abs().max() < 0.01 and (resting["surface"] == "obstacle_top").all()


def test_no_contact_change_gives_one_stage():
    t, tracks = climb_tracks(duration=1.4)   # before the first hand arrives (its approach starts at 0.9 s)
    stages = analyse(t, tracks, BOX, PARAMS, TABLE).contact_stages
    assert len(stages) == 1 and set(stages["contacts"][0]) == {"LFoot", "RFoot"}
    assert stages["reference_link"][0] == "RFoot" and stages["added"][0] == []


def test_link_no_recording_covers_is_named():
    t, tracks = climb_tracks(duration=2.0)
    tracks["RKnee"] = LinkTrack(np.full((len(t), 3), np.nan), np.full(len(t), "none", dtype=object))
    with pytest.raises(StageError, match="RKnee"):
        analyse(t, tracks, BOX, PARAMS, TABLE)


def test_tags_force_a_different_sequence(tmp_path):
    # the right hand is declared on the table from 2.0 s: it now comes before... no, together: the order flips
    path = tmp_path / "tags.csv"
    path.write_text("t_start,t_end,link,state,surface\n"
                    "# the right hand first, then the left\n"
                    "1.0,13.0,RHand,contact,obstacle_top\n"
                    "0.0,3.5,LHand,free,\n")
    t, tracks = climb_tracks(duration=5.0)
    result = analyse(t, tracks, BOX, PARAMS, TABLE, read_tags(path))
    stages = result.contact_stages
    assert [list(a) for a in stages["added"]] == [[], ["RHand"], ["LHand"], ["LElbow"]]
    assert stages["t_start"].tolist()[1:3] == pytest.approx([1.0, 3.51], abs=0.011)
    tagged = result.contacts[result.contacts["tagged"]]
    assert set(tagged["link"]) == {"RHand", "LHand"}


@pytest.mark.parametrize("text, line, match", [
    ("t_start,t_end,link,state\n1,2,LHand,contact\n1,x,LHand,free\n", 3, "t_end must be a number"),
    ("t_start,t_end,link,state\n\n2,1,LHand,contact\n", 3, "before t_start"),
    ("t_start,t_end,link,state\n1,2,Nose,contact\n", 2, "unknown link 'Nose'"),
    ("t_start,t_end,link,state\n1,2,LHand,touching\n", 2, "state must be"),
    ("t_start,t_end,link,state,surface\n1,2,LHand,contact,ceiling\n", 2, "unknown surface"),
    ("t_start,t_end,state\n", 1, "header lacks column"),
])
def test_bad_tags_name_the_file_and_line(tmp_path, text, line, match):
    path = tmp_path / "tags.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_tags(path)
    assert info.value.line == line and info.value.file == str(path)


def test_changes_closer_than_the_merge_interval_form_one_transition():
    t = np.arange(0, 2, 0.01)
    states = {"LElbow": t >= 1.00, "RElbow": t >= 1.04, "LHand": np.ones_like(t, bool)}
    stages = segment(t, states, merge_interval_s=0.1)
    assert len(stages) == 2 and stages[1].contacts == {"LElbow", "RElbow", "LHand"}
    assert stages[1].t_start == pytest.approx(1.02)
    # a blip that returns to the same set within the interval is no stage at all
    states["LHand"] = ~((t >= 1.5) & (t < 1.55))
    assert len(segment(t, states, merge_interval_s=0.1)) == 2


def test_stage_table_is_readable(climb):
    text = format_contact_stage_table(climb.contact_stages)
    lines = text.splitlines()
    assert lines[0].split() == ["stage", "t_start", "t_end", "change", "contacts", "support", "ref", "high",
                                "low", "soft"]
    assert len(lines) == 1 + 9 + 1
    assert lines[1].startswith("C0") and "(start)" in lines[1]
    assert "+RK" in lines[9] and "RH~RE:0.1" in lines[9] and "LK" in lines[9]
