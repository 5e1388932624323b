"""`mcplan synth --style NAME` and `--real-skeleton`: every style performs its own contact sequence.

Short demos on a coarse IK grid (as in test_synth.py).  The expected sequences
are written out here, independently of mcplan/synth/styles.py.
"""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mcplan.cli import main
from mcplan.config import load_config
from stages.runner import run_stage
from stages.ingest.motive import read_motive_csv
from stages.ingest.mvnx import read_mvnx

FAST = ["--duration", "12", "--rate-xsens", "30", "--rate-optitrack", "40",
        "--set", "synth.motion_rate_hz=25", "--set", "synth.ik_iterations=12"]
# release-before-place's 0.3 s swing keeps its skin points 6 cm clear only with the default IK iterations
FAST_STYLE = {"release-before-place": ["--set", "synth.ik_iterations=25"]}

# style -> the (added, removed) event of every stage after C0
SEQUENCES = {
    "classic": [("LHand", ""), ("RHand", ""), ("LElbow", ""), ("RElbow", ""), ("", "LFoot"), ("LKnee", ""),
                ("", "RFoot"), ("RKnee", "")],
    "knees-first": [("LHand", ""), ("RHand", ""), ("", "LFoot"), ("LKnee", ""), ("", "RFoot"), ("RKnee", ""),
                    ("LElbow", ""), ("RElbow", "")],
    "fists-and-knees": [("LHand", ""), ("RHand", ""), ("", "LFoot"), ("LKnee", ""), ("", "RFoot"),
                        ("RKnee", "")],
    "release-before-place": [("LHand", ""), ("RHand", ""), ("LElbow", ""), ("RElbow", ""), ("", "LFoot"),
                             ("LKnee", ""), ("", "RFoot"), ("RKnee", "")],
    "lean-start": [("LHand", ""), ("RHand", ""), ("LElbow", ""), ("RElbow", ""), ("", "LFoot"), ("LKnee", ""),
                   ("", "RFoot"), ("RKnee", "")],
}
SEEDS = (3, 4)
# digests of the default style's demos (FAST, seeds 3 and 4): a change of the generator's output shows here.
# Renewed when free links began to keep their skin points 6 cm clear (synth.clearance_m, skeleton.skin_points);
# before: 3: c39d33d3..., 4: 53bc34b5... (as written before styles existed)
DEFAULT_DIGESTS = {3: "054962aac6c194a18ece047757f9ef2ed543efe5bccb75fa1c516cec7ff8b116",
                   4: "3f6e59e7c2127087edbb6198e9c91b1c0bf33e57a096a7c799180bbeaeb7f3f3"}


def folder_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(f"{p.relative_to(folder).as_posix()}\0{hashlib.sha256(p.read_bytes()).hexdigest()}\n".encode())
    return h.hexdigest()


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("styles")
    cache = {}

    def get(style: str, seed: int, *extra) -> Path:
        key = (style, seed, extra)
        if key not in cache:
            out = root / f"{style}-{seed}{'-'.join(('',) + extra)}"
            assert main(["synth", "--out", str(out), "--seed", str(seed), "--style", style, *extra, *FAST,
                         *FAST_STYLE.get(style, [])]) == 0
            cache[key] = out
        return cache[key]
    return get


def events(folder: Path) -> list[tuple[str, str]]:
    with open(folder / "truth" / "stages.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [(r["added"], r["removed"]) for r in rows[1:]]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("style", sorted(SEQUENCES))
def test_truth_sequence_is_the_styles(demos, style, seed):
    assert events(demos(style, seed)) == SEQUENCES[style]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("style", ["classic", "fists-and-knees"])
def test_real_skeleton_performs_the_styles_sequence(demos, style, seed):
    assert events(demos(style, seed, "--real-skeleton")) == SEQUENCES[style]


@pytest.mark.parametrize("style", sorted(SEQUENCES))
def test_files_parse_with_the_ingest_readers(demos, style):
    folder = demos(style, SEEDS[0])
    rec = read_mvnx(folder / "xsens.mvnx")
    take = read_motive_csv(folder / "optitrack.csv")
    assert rec.n_frames == 12 * 30 + 1 and len(rec.segments) == 23
    assert take.n_frames > rec.n_frames and take.marker("LPatella") is not None


@pytest.mark.parametrize("seed", SEEDS)
def test_default_style_is_byte_identical_to_its_pinned_digest(demos, seed):
    assert folder_digest(demos("classic", seed)) == DEFAULT_DIGESTS[seed]


def test_release_before_place_leaves_0_3_s_with_fewer_supports(demos):
    stages = pd.read_csv(demos("release-before-place", SEEDS[0]) / "truth" / "stages.csv").fillna("")
    released = stages[stages.removed != ""]
    np.testing.assert_allclose((released.t_end - released.t_start).to_numpy(), 0.3, atol=1e-3)


def test_lean_start_begins_leaning_30_degrees_forward(demos):
    seg = pd.read_parquet(demos("lean-start", SEEDS[0]) / "truth" / "segments.parquet")
    upright = pd.read_parquet(demos("classic", SEEDS[0]) / "truth" / "segments.parquet")

    def trunk_lean_deg(df):
        d = df.loc[0, ["T8_x", "T8_z"]].to_numpy(float) - df.loc[0, ["Pelvis_x", "Pelvis_z"]].to_numpy(float)
        return np.degrees(np.arctan2(d[0], d[1]))
    assert 20.0 <= trunk_lean_deg(seg) - trunk_lean_deg(upright) <= 40.0


def test_fists_rest_on_the_knuckles(demos):
    body = pd.read_csv(demos("fists-and-knees", SEEDS[0]) / "truth" / "body.csv")
    flat = pd.read_csv(demos("classic", SEEDS[0]) / "truth" / "body.csv")

    def hand_point(df):
        return abs(float(df[(df.kind == "contact_point") & (df.name == "LHand")].y.iloc[0]))
    assert hand_point(body) > hand_point(flat) + 0.03     # further from the wrist: under the knuckles


def _world_point(seg: pd.DataFrame, segment: str, local, rows) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    q = seg.loc[rows, [f"{segment}_qx", f"{segment}_qy", f"{segment}_qz", f"{segment}_qw"]].to_numpy(float)
    origin = seg.loc[rows, [f"{segment}_x", f"{segment}_y", f"{segment}_z"]].to_numpy(float)
    return Rotation.from_quat(q).apply(np.asarray(local, float)) + origin


def test_real_skeleton_kneels_with_the_knee_joint_10_to_16_cm_up_and_feet_2_to_4_cm_up(demos):
    folder = demos("classic", SEEDS[0], "--real-skeleton")
    seg = pd.read_parquet(folder / "truth" / "segments.parquet")
    stages = pd.read_csv(folder / "truth" / "stages.csv")
    last = stages.iloc[-1]
    kneeling = seg.index[(seg.time_s > last.t_start + 0.3) & (seg.time_s < last.t_end - 0.1)]
    for knee in ("LeftLowerLeg", "RightLowerLeg"):        # the segment's origin is the knee joint
        height = seg.loc[kneeling, f"{knee}_z"].to_numpy() - 0.65
        assert 0.10 <= height.min() and height.max() <= 0.16, knee
    rec = read_mvnx(folder / "xsens.mvnx")
    first = stages.iloc[0]
    standing = seg.index[(seg.time_s > 0.1) & (seg.time_s < first.t_end - 0.1)]
    for side in ("Left", "Right"):
        foot = f"{side}Foot"
        heel = rec.segment_points[foot][f"p{side}HeelCenter"]     # the suit's sole point under the heel
        height = _world_point(seg, foot, heel, standing)[:, 2]
        assert 0.02 <= height.min() and height.max() <= 0.04, foot


def test_real_skeleton_fists_roll_the_wrist_up_2_to_6_cm_while_resting(demos):
    folder = demos("fists-and-knees", SEEDS[0], "--real-skeleton")
    seg = pd.read_parquet(folder / "truth" / "segments.parquet")
    distances = pd.read_parquet(folder / "truth" / "contact_distances.parquet")
    assert events(folder) == SEQUENCES["fists-and-knees"]
    for side, link in (("Left", "LHand"), ("Right", "RHand")):
        resting = distances[f"{link}_in_contact"].to_numpy()
        wrist = seg.loc[resting, f"{side}Hand_z"].to_numpy()      # the hand segment's origin
        assert 0.02 <= wrist.max() - wrist.min() <= 0.06, link


# --- the contacts stage with config/defaults.yaml on these demos -------------------------------------------
BOUNDARY_TOLERANCE_S = 0.060


def detected_stages(folder: Path) -> pd.DataFrame:
    out = folder.parent / f"{folder.name}-out"
    run_stage("ingest", folder, out_root=out)
    return pd.read_parquet(run_stage("contacts", folder, out_root=out, config=load_config()).stage_dir
                           / "contact_stages.parquet")


@pytest.mark.parametrize("style, real", [(style, False) for style in sorted(SEQUENCES)]
                         + [("classic", True), ("fists-and-knees", True)])
def test_contacts_defaults_find_the_styles_sequence(demos, style, real):
    """Same contact sets as the truth, boundaries within 60 ms (measured on these 12 s, 30 Hz demos, seed 3:
    max 19-53 ms), no contact stage without a contact."""
    folder = demos(style, SEEDS[0], *(["--real-skeleton"] if real else []))
    stages = detected_stages(folder)
    truth = pd.read_csv(folder / "truth" / "stages.csv").fillna("")
    assert [set(c) for c in stages["contacts"]] == [set(filter(None, c.split(";"))) for c in truth["contacts"]]
    assert all(len(c) for c in stages["contacts"])
    errors = stages["t_start"].to_numpy()[1:] - truth["t_start"].to_numpy()[1:]
    assert np.abs(errors).max() <= BOUNDARY_TOLERANCE_S, np.round(errors * 1000)


def test_a_forearm_near_the_table_is_no_contact(demos):
    """fists-and-knees never puts a forearm down: 7 stages.  The old defaults found 11 here: the RElbow, kept
    only 3.0 cm above the table by the generator, flickered in and out of contact; the generator now keeps a
    free link's points 6 cm clear, beyond the 4 cm a resting point may sit above its surface."""
    folder = demos("fists-and-knees", SEEDS[0])
    stages = detected_stages(folder)
    assert len(stages) == 7
    assert not any({"LElbow", "RElbow"} & set(c) for c in stages["contacts"])
    distances = pd.read_parquet(folder / "truth" / "contact_distances.parquet")
    assert distances["RElbow_distance_m"].min() >= 0.058     # the generator's clearance, 6 cm (IK to 2 mm)
