"""The ingest stage on the committed sample demos, against their ground truth (data/raw/<demo>/truth/)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from stages.ingest.frames import gap_runs
from stages.runner import run_stage

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
DEMOS = ("table_climb", "table_climb_small")


def ingest_demo(demo_dir: Path, out_root: Path) -> dict:
    """Run the stage and gather what the checks compare, with the truth beside it."""
    outcome = run_stage("ingest", demo_dir, out_root=out_root, force=True)
    truth = yaml.safe_load((demo_dir / "truth" / "transforms.yaml").read_text())
    return {"outcome": outcome, "truth": truth,
            "markers": pq.read_table(outcome.stage_dir / "markers.parquet").to_pandas(),
            "segments": pq.read_table(outcome.stage_dir / "xsens_segments.parquet").to_pandas(),
            "true_markers": pq.read_table(demo_dir / "truth" / "markers.parquet").to_pandas(),
            "true_segments": pq.read_table(demo_dir / "truth" / "segments.parquet").to_pandas()}


@pytest.fixture(scope="module", params=DEMOS)
def demo(request, tmp_path_factory):
    folder = RAW / request.param
    return ingest_demo(folder, tmp_path_factory.mktemp(request.param))


def _angle_deg(Ra, Rb) -> float:
    cos = (np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))))


def test_clock_offset_within_10_ms(demo):
    estimated = demo["outcome"].manifest["summary"]["clock_offset_s"]
    assert abs(estimated - demo["truth"]["clock_offset_s"]) < 0.010


def test_xsens_to_obstacle_within_1_cm_and_1_degree(demo):
    pose = demo["outcome"].manifest["summary"]["xsens_to_obstacle"]
    true = demo["truth"]["xsens_to_obstacle"]
    assert np.linalg.norm(np.array(pose["translation"]) - true["translation"]) < 0.01
    assert _angle_deg(pose["rotation"], true["rotation"]) < 1.0
    assert pose["rms_m"] < 0.005


def test_markers_within_3_mm_rms_of_the_noise_free_truth(demo):
    m, t = demo["markers"], demo["true_markers"]
    names = [c[:-2] for c in t.columns if c.endswith("_x")]
    squared = []
    for name in names:
        valid = m[f"{name}_valid"].to_numpy()
        err = m[[f"{name}_{a}" for a in "xyz"]].to_numpy()[valid] - t[[f"{name}_{a}" for a in "xyz"]].to_numpy()[valid]
        squared.append(np.sum(err ** 2, axis=1))
        assert np.sqrt(squared[-1].mean()) < 0.003, name
    assert np.sqrt(np.concatenate(squared).mean()) < 0.003


def test_no_frame_dropped_and_times_on_the_xsens_clock(demo):
    m, t = demo["markers"], demo["true_markers"]
    assert len(m) == demo["truth"]["optitrack_frames"] == len(t)
    assert len(demo["segments"]) == demo["truth"]["xsens_frames"] == len(demo["true_segments"])
    assert np.abs(m["time_s"].to_numpy() - t["time_s"].to_numpy()).max() < 0.010
    assert np.allclose(demo["segments"]["time_s"], demo["true_segments"]["time_s"], rtol=0, atol=1e-6)


def test_validity_matches_the_gaps_and_long_gaps_stay_missing(demo):
    m, t = demo["markers"], demo["true_markers"]
    rate = demo["outcome"].manifest["summary"]["optitrack"]["frame_rate_hz"]
    long_gaps = 0
    for name in [c[:-8] for c in t.columns if c.endswith("_visible")]:
        visible = t[f"{name}_visible"].to_numpy()
        assert (m[f"{name}_valid"].to_numpy() == visible).all(), name
        for a, b in gap_runs(visible):
            filled = m[f"{name}_filled"].to_numpy()[a:b]
            if (b - a) / rate > 0.1 + 1e-9 or a == 0 or b == len(visible):
                assert not filled.any(), f"{name} frames {a}-{b}"
                long_gaps += (b - a) / rate >= 0.5
            else:
                assert filled.all(), f"{name} frames {a}-{b}"
    assert long_gaps >= 1


def test_segments_in_the_obstacle_frame_match_the_truth(demo):
    s, t = demo["segments"], demo["true_segments"]
    for segment in ("Pelvis", "LeftHand", "RightFoot"):
        err = s[[f"{segment}_{a}" for a in "xyz"]].to_numpy() - t[[f"{segment}_{a}" for a in "xyz"]].to_numpy()
        assert np.linalg.norm(err, axis=1).max() < 0.01, segment
        q = s[[f"{segment}_q{a}" for a in "wxyz"]].to_numpy()
        tq = t[[f"{segment}_q{a}" for a in "wxyz"]].to_numpy()
        assert np.abs(np.sum(q * tq, axis=1)).min() > np.cos(np.radians(1.0) / 2)
