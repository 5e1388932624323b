"""One default contacts configuration for the synthetic styles, their real-skeleton variants and real recordings.

`mcplan synth --style S [--real-skeleton]` demos through ingest and contacts with
config/defaults.yaml alone, against the generator's truth (truth/stages.csv):
the same contact sets in the same order, every boundary within 60 ms, and no
contact stage without a contact.  The demos are full length (22.1 s, 100 Hz
Xsens, 120 Hz OptiTrack) on a coarse IK grid (25 Hz, 12 iterations; the
release-before-place style needs a 50 Hz grid, its 0.3 s swing is too short for
25 Hz).  Measured when the defaults were made one (max |boundary error|, ms):

| style | plain seeds 3 / 4 / 5 | --real-skeleton seeds 3 / 4 / 5 |
|---|---|---|
| classic | 30 / 40 / 30 | 30 / 40 / 30 |
| knees-first | 40 / 50 / 40 | 20 / 40 / 30 |
| fists-and-knees (7 stages) | 40 / 40 / 40 | 30 / 40 / 30 |
| release-before-place | 30 / 40 / 30 | 30 / 30 / 30 |
| lean-start | 30 / 40 / 30 | 30 / 40 / 30 |

Every other style has 9 stages, as its truth.  The fast counterpart, on the short
demos of test_synth_styles.py, is test_contacts_defaults_find_the_styles_sequence.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mcplan.cli import main
from mcplan.config import load_config
from stages.runner import run_stage

BOUNDARY_TOLERANCE_S = 0.060
GRID = ["--set", "synth.motion_rate_hz=25", "--set", "synth.ik_iterations=12"]
GRID_SHORT_SWING = ["--set", "synth.motion_rate_hz=50"]
STYLES = ("classic", "knees-first", "fists-and-knees", "release-before-place", "lean-start")
SEEDS = (3, 4, 5)


@pytest.fixture(scope="module")
def detected(tmp_path_factory):
    """(style, seed, real) -> (truth stages, detected stages), made on first use."""
    root = tmp_path_factory.mktemp("defaults")
    cache = {}

    def get(style: str, seed: int, real: bool):
        key = (style, seed, real)
        if key not in cache:
            demo = root / f"{style}-{seed}{'-real' if real else ''}"
            grid = GRID_SHORT_SWING if style == "release-before-place" else GRID
            args = ["synth", "--out", str(demo), "--seed", str(seed), "--style", style, *grid]
            assert main(args + (["--real-skeleton"] if real else [])) == 0
            out = root / "out" / demo.name
            run_stage("ingest", demo, out_root=out)
            outcome = run_stage("contacts", demo, out_root=out, config=load_config())
            stages = pd.read_parquet(outcome.stage_dir / "contact_stages.parquet")
            with open(demo / "truth" / "stages.csv", newline="") as fh:
                truth = [{"t_start": float(r["t_start"]), "contacts": set(filter(None, r["contacts"].split(";")))}
                         for r in csv.DictReader(fh)]
            cache[key] = truth, stages
        return cache[key]
    return get


def check(truth, stages) -> np.ndarray:
    """Boundary errors (s) after asserting the same contact sets and no empty stage."""
    found = [set(c) for c in stages["contacts"]]
    assert found == [t["contacts"] for t in truth], (len(found), len(truth), list(stages["contacts"]))
    assert all(found), "a contact stage without any contact"
    errors = stages["t_start"].to_numpy()[1:] - np.array([t["t_start"] for t in truth[1:]])
    assert np.all(np.abs(errors) <= BOUNDARY_TOLERANCE_S), np.round(errors * 1000)
    return errors


@pytest.mark.slow  # 30 full-length demos, ~20 s each
@pytest.mark.parametrize("real", [False, True], ids=["plain", "real-skeleton"])
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("style", STYLES)
def test_defaults_reproduce_every_styles_truth_sequence(detected, style, seed, real):
    check(*detected(style, seed, real))


def test_defaults_are_the_only_contacts_configuration():
    assert not (Path(__file__).resolve().parents[1] / "config" / "real_skeleton.yaml").exists()
    points = load_config()["contacts"]["link_points"]
    knee = points["LKnee"]["candidates"]
    assert knee["shin"] == {"along": "LeftFoot", "at": 0.35, "radius_m": 0.05}
    assert set(points["LHand"]["candidates"]) == {"palm", "knuckles", "wrist"}
