"""Write an OptiTrack Motive 1.23 CSV export of labelled markers.

Layout as Motive writes it: one key,value metadata line, a blank line, the
``Type``, ``Name`` and ``ID`` rows (first cell empty, the row label in the
second), a ``Position`` row, the column header ``Frame,Time (Seconds),X,Y,Z,...``
and one row per frame; millimetres, six decimals, CRLF line ends, and an
empty cell wherever a marker was not seen.
"""

from __future__ import annotations

import hashlib

import numpy as np


def motive_marker_id(name: str, seed: int) -> str:
    """A stable 128-bit hexadecimal ID like the ones Motive assigns."""
    return hashlib.md5(f"{seed}:{name}".encode()).hexdigest().upper()


def write_motive_csv(path, names, positions_mm: np.ndarray, visible: np.ndarray, rate: float,
                     take_name: str, start_time: str, start_frame: int, seed: int) -> None:
    """``positions_mm``: (N, M, 3) in Motive's world; ``visible``: (N, M) booleans."""
    n = len(positions_mm)
    meta = ["Format Version", "1.23", "Take Name", take_name, "Take Notes", "",
            "Capture Frame Rate", f"{rate:.6f}", "Export Frame Rate", f"{rate:.6f}",
            "Capture Start Time", start_time, "Capture Start Frame", str(start_frame),
            "Total Frames in Take", str(n), "Total Exported Frames", str(n),
            "Rotation Type", "Quaternion", "Length Units", "Millimeters", "Coordinate Space", "Global"]
    lines = [",".join(meta), ""]
    lines.append(",Type," + ",".join("Marker" for _ in names for _ in range(3)))
    lines.append(",Name," + ",".join(name for name in names for _ in range(3)))
    lines.append(",ID," + ",".join(f'"{motive_marker_id(name, seed)}"' for name in names for _ in range(3)))
    lines.append(",," + ",".join("Position" for _ in names for _ in range(3)))
    lines.append("Frame,Time (Seconds)," + ",".join("X,Y,Z" for _ in names))
    for k in range(n):
        cells = [str(k), f"{k / rate:.6f}"]
        for m in range(len(names)):
            if visible[k, m]:
                cells += [f"{v:.6f}" for v in positions_mm[k, m]]
            else:
                cells += ["", "", ""]
        lines.append(",".join(cells))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("\r\n".join(lines) + "\r\n")


def occlusion_mask(rng: np.random.Generator, n_frames: int, names, rate: float, params: dict,
                   long_gap_marker: str, long_gap_window: tuple[int, int]) -> np.ndarray:
    """Visibility (N, M): short gaps scattered over the skin markers, one long gap on a contact link."""
    visible = np.ones((n_frames, len(names)), dtype=bool)
    skin = [i for i, name in enumerate(names) if not name.startswith("Table")]
    lo, hi = params["short_gap_frames"]
    for _ in range(params["short_gaps"]):
        m = skin[rng.integers(len(skin))]
        length = int(rng.integers(lo, hi + 1))
        start = int(rng.integers(0, max(1, n_frames - length)))
        visible[start:start + length, m] = False
    length = int(np.ceil(params["long_gap_s"] * rate))
    a, b = long_gap_window
    start = int(rng.integers(a, max(a + 1, b - length)))
    visible[start:start + length, names.index(long_gap_marker)] = False
    return visible
