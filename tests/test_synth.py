"""`mcplan synth` on short demos: real-file structure, determinism, seeds, duration scaling.

Files are read with small independent readers (ElementTree, csv), not the
project's ingest.  The IK grid is coarsened for speed (synth.motion_rate_hz).
"""

from __future__ import annotations

import csv
import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from mcplan.cli import main

NS = {"m": "http://www.xsens.com/mvn/mvnx"}
FAST = ["--set", "synth.motion_rate_hz=25", "--set", "synth.ik_iterations=12"]


def synth(out: Path, *extra) -> Path:
    assert main(["synth", "--out", str(out), *extra, *FAST]) == 0
    return out


@pytest.fixture(scope="module")
def short_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "short"
    return synth(out, "--seed", "5", "--duration", "10", "--rate-xsens", "30", "--rate-optitrack", "40",
                 "--clock-offset", "-0.5")


def digests(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def numbers(element) -> np.ndarray:
    return np.array(element.text.split(), dtype=float)


def test_mvnx_has_the_mvn_structure(short_demo):
    root = ET.parse(short_demo / "xsens.mvnx").getroot()
    assert root.tag == "{http://www.xsens.com/mvn/mvnx}mvnx" and root.get("version") == "4"
    assert root.find("m:mvn", NS) is not None and root.find("m:comment", NS) is not None
    subject = root.find("m:subject", NS)
    assert subject.get("frameRate") == "30" and subject.get("segmentCount") == "23"
    segments = subject.findall("m:segments/m:segment", NS)
    assert [s.get("label") for s in segments][:7] == ["Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head"]
    assert len(segments) == 23 and all(s.find("m:points/m:point/m:pos_b", NS) is not None for s in segments)
    joints = subject.findall("m:joints/m:joint", NS)
    assert len(joints) == 22 and joints[0].get("label") == "jL5S1"
    assert joints[0].find("m:connector1", NS).text == "Pelvis/jL5S1"
    assert len(subject.findall("m:footContactDefinition/m:contactDefinition", NS)) == 4
    frames = subject.findall("m:frames/m:frame", NS)
    assert [f.get("type") for f in frames[:3]] == ["identity", "tpose", "tpose-isb"]
    assert all(f.get("index") is None for f in frames[:3])
    normal = frames[3:]
    assert len(normal) == 10 * 30 + 1 and all(f.get("type") == "normal" for f in normal)
    assert [int(f.get("index")) for f in normal[:3]] == [0, 1, 2]
    sizes = {"orientation": 92, "position": 69, "velocity": 69, "acceleration": 69, "angularVelocity": 69,
             "angularAcceleration": 69, "footContacts": 4, "jointAngle": 66, "centerOfMass": 3}
    for name, size in sizes.items():
        assert numbers(normal[100].find(f"m:{name}", NS)).size == size, name
    quats = numbers(normal[100].find("m:orientation", NS)).reshape(23, 4)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=2e-6)
    identity = numbers(frames[0].find("m:orientation", NS)).reshape(23, 4)
    np.testing.assert_array_equal(identity, np.tile([1.0, 0, 0, 0], (23, 1)))
    # in the identity pose the arms point straight out to the sides at shoulder height
    pos = numbers(frames[0].find("m:position", NS)).reshape(23, 3)
    right_hand, left_hand = pos[10], pos[14]
    assert right_hand[1] < -0.6 and left_hand[1] > 0.6 and abs(right_hand[2] - left_hand[2]) < 1e-9


def read_motive(path: Path):
    raw = path.read_bytes()
    rows = list(csv.reader(raw.decode().splitlines()))
    return raw, rows


def test_motive_csv_has_the_1_23_structure(short_demo):
    raw, rows = read_motive(short_demo / "optitrack.csv")
    assert b"\r\n" in raw and raw.count(b"\r\n") == raw.count(b"\n")
    meta = dict(zip(rows[0][::2], rows[0][1::2]))
    assert meta["Format Version"] == "1.23" and meta["Length Units"] == "Millimeters"
    assert meta["Export Frame Rate"] == "40.000000"
    assert rows[1] == []
    assert rows[2][:2] == ["", "Type"] and rows[3][:2] == ["", "Name"] and rows[4][:2] == ["", "ID"]
    assert rows[5][:3] == ["", "", "Position"]
    assert rows[6][:5] == ["Frame", "Time (Seconds)", "X", "Y", "Z"]
    names = rows[3][2::3]
    assert set(names) >= {"LHandBack", "ROlecranon", "LPatella", "RHeel", "TableCorner", "TableA", "TableB"}
    data = rows[7:]
    assert len(data) == int(meta["Total Exported Frames"])
    assert [int(r[0]) for r in data[:3]] == [0, 1, 2] and float(data[40][1]) == pytest.approx(1.0)
    # Motive's world is Y-up: the table corner marker sits at the table height on Y (mm)
    corner = names.index("TableCorner")
    y = np.array([float(r[2 + 3 * corner + 1]) for r in data if r[2 + 3 * corner + 1]])
    assert np.median(y) == pytest.approx(650.0, abs=1.0)


def gap_lengths(rows, name) -> list[int]:
    names = rows[3][2::3]
    col = 2 + 3 * names.index(name)
    blank = np.array([r[col] == "" for r in rows[7:]], dtype=int)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], blank, [0]])))
    return list(edges[1::2] - edges[::2])


def test_motive_csv_has_short_gaps_and_one_long_gap_on_a_contact_link(short_demo):
    _, rows = read_motive(short_demo / "optitrack.csv")
    names = rows[3][2::3]
    lengths = [n for name in names for n in gap_lengths(rows, name)]
    assert sum(2 <= n <= 20 for n in lengths) >= 5
    assert max(gap_lengths(rows, "LOlecranon")) >= 0.5 * 40


def test_scene_yaml_has_the_design_layout(short_demo):
    scene = yaml.safe_load((short_demo / "scene.yaml").read_text())
    human = scene["human"]
    assert human["body_height"] == 1.75
    assert human["obstacle"]["size"] == [0.8, 3.8, 0.65]
    assert human["obstacle"]["markers"] == ["TableCorner", "TableA", "TableB"]
    assert human["obstacle"]["corner_marker_position"] == [0.0, 1.9, 0.65]
    assert human["optitrack"] == {"up_axis": "y"}
    assert human["xsens_to_obstacle"] == {"translation": [-0.9, 0.1, 0.0], "yaw_deg": 12.0}
    assert scene["robot"]["obstacle"]["size"] == [0.8, 1.2, 0.25]


def test_truth_clock_offset_and_stage_table(short_demo):
    truth = yaml.safe_load((short_demo / "truth" / "transforms.yaml").read_text())
    assert truth["clock_offset_s"] == -0.5
    # OptiTrack frame 0 is at Xsens time -0.5 s
    assert truth["optitrack_time_span_s_on_xsens_clock"][0] == pytest.approx(-0.5)
    with open(short_demo / "truth" / "stages.csv") as fh:
        stages = list(csv.DictReader(fh))
    assert [s["contacts"] for s in stages][-1] == "LHand;RHand;LElbow;RElbow;LKnee;RKnee"
    assert [s["removed"] for s in stages] == ["", "", "", "", "", "LFoot", "", "RFoot", ""]
    assert float(stages[0]["t_start"]) == 0.0 and float(stages[-1]["t_end"]) == pytest.approx(10.0)


@pytest.mark.slow  # two more demos synthesized
def test_same_arguments_give_identical_files_and_other_seeds_differ(short_demo, tmp_path):
    again = synth(tmp_path / "again", "--seed", "5", "--duration", "10", "--rate-xsens", "30",
                  "--rate-optitrack", "40", "--clock-offset", "-0.5")
    assert digests(again) == digests(short_demo)
    other = synth(tmp_path / "other", "--seed", "6", "--duration", "10", "--rate-xsens", "30",
                  "--rate-optitrack", "40", "--clock-offset", "-0.5")
    d_other, d_short = digests(other), digests(short_demo)
    assert d_other["optitrack.csv"] != d_short["optitrack.csv"]
    assert d_other["xsens.mvnx"] != d_short["xsens.mvnx"]


@pytest.mark.slow  # a 40 s demo synthesized
def test_duration_scales_the_demo(short_demo, tmp_path):
    long = synth(tmp_path / "d40", "--duration", "40", "--rate-xsens", "10", "--rate-optitrack", "10",
                 "--set", "synth.motion_rate_hz=8")
    t_short = yaml.safe_load((short_demo / "truth" / "transforms.yaml").read_text())
    t_long = yaml.safe_load((long / "truth" / "transforms.yaml").read_text())
    assert t_short["xsens_time_span_s"] == [0.0, 10.0] and t_long["xsens_time_span_s"] == [0.0, 40.0]
    assert t_short["xsens_frames"] == 301 and t_long["xsens_frames"] == 401   # 30 Hz and 10 Hz

    def stage_starts(folder):
        with open(folder / "truth" / "stages.csv") as fh:
            return np.array([float(r["t_start"]) for r in csv.DictReader(fh)])
    np.testing.assert_allclose(stage_starts(long), 4.0 * stage_starts(short_demo), atol=1e-3)


def test_bad_arguments_are_one_clear_error(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "x"), "--duration", "2"]) == 2
    assert "too short" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    (tmp_path / "notes.txt").write_text("keep me")
    assert main(["synth", "--out", str(tmp_path), "--duration", "8"]) == 2
    assert "not a demo folder (contains notes.txt)" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "keep me"


def test_short_demo_optitrack_is_the_noisy_truth_on_the_offset_clock(short_demo):
    """The committed demos' clock and noise check holds for another seed, rate and offset.

    (The 5 mm / 2 cm contact checks are run on the committed demos only: this
    coarse IK grid, chosen for speed, does not hold contacts that tightly.)
    """
    from helpers.synth_truth import assert_optitrack_is_noisy_truth

    assert_optitrack_is_noisy_truth(short_demo)
