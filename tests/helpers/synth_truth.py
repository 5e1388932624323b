"""Checks of a synthetic demo folder against its truth/ files, shared by the committed demos' tests and the
synthesizer's own (tests of a freshly generated short demo)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pandas as pd
import yaml


def assert_optitrack_is_noisy_truth(folder: Path) -> None:
    """optitrack.csv is truth/markers.parquet seen from Motive's frame (truth/transforms.yaml), in mm, on the
    clock offset by clock_offset_s, with the same visibility and 0.7-1.3 mm of noise."""
    truth = yaml.safe_load((folder / "truth" / "transforms.yaml").read_text())
    R = np.array(truth["motive_to_obstacle"]["rotation"])
    t = np.array(truth["motive_to_obstacle"]["translation"])
    markers = pd.read_parquet(folder / "truth" / "markers.parquet")
    with open(folder / "optitrack.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    rate = float(dict(zip(rows[0][::2], rows[0][1::2]))["Export Frame Rate"])
    np.testing.assert_allclose(markers.time_s, np.arange(len(rows) - 7) / rate + truth["clock_offset_s"],
                               atol=1e-6)
    names = rows[3][2::3]
    errors = []
    for i, name in enumerate(names):
        cells = [r[2 + 3 * i: 5 + 3 * i] for r in rows[7:]]
        seen = np.array([c[0] != "" for c in cells])
        np.testing.assert_array_equal(seen, markers[f"{name}_visible"].to_numpy())
        xyz = np.array([[float(v) for v in c] for c, s in zip(cells, seen) if s]) / 1000.0 @ R.T + t
        errors.append(xyz - markers.loc[seen, [f"{name}_{a}" for a in "xyz"]].to_numpy())
    sigma = np.std(np.concatenate(errors))
    assert 0.0007 <= sigma <= 0.0013
