"""Small C3D files written with the ``c3d`` package's writer, and byte-level edits of their parameters."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import c3d
import numpy as np

from stages.ingest.frames import up_axis_rotation
from stages.ingest.motive import read_motive_csv

UNIT_STRINGS = {"mm": "mm", "cm": "cm", "m": "m"}


def write_c3d(path: Path, labels: list[str], xyz: np.ndarray, *, rate: float = 100.0, unit: str = "mm",
              first_frame: int = 1, invalid: np.ndarray | None = None, extra_labels: dict | None = None,
              more_labels: list[str] | None = None, integer_scale: float | None = None) -> Path:
    """A float C3D of (n, points, 3) coordinates in ``unit``; NaN or ``invalid`` (n, points) -> residual -1.

    With ``integer_scale`` the coordinates are stored as 16-bit integers times that scale instead.

    ``more_labels`` go into POINT:LABELS2; ``extra_labels`` {parameter: labels} adds POINT string lists
    such as ANGLES.
    """
    writer = c3d.Writer(point_rate=rate, analog_rate=0.0, point_scale=integer_scale or -1.0,
                        point_units=UNIT_STRINGS[unit])
    _add_labels(writer, "LABELS", labels)
    if more_labels:
        _add_labels(writer, "LABELS2", more_labels)
    for name, values in (extra_labels or {}).items():
        _add_labels(writer, name, values)
    writer.set_start_frame(first_frame)
    bad = ~np.all(np.isfinite(xyz), axis=2) if invalid is None else (invalid | ~np.all(np.isfinite(xyz), axis=2))
    frames = []
    for i in range(len(xyz)):
        points = np.zeros((xyz.shape[1], 5), np.float32)
        points[:, :3] = np.nan_to_num(xyz[i])
        points[bad[i], 3] = -1.0
        frames.append((points, np.zeros((0, 0), np.float32)))
    writer.add_frames(frames)
    with open(path, "wb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the writer's note that the file has no analog channels
        writer.write(fh)
    return Path(path)


def _add_labels(writer, name: str, labels: list[str]) -> None:
    width = max(1, max(len(s) for s in labels))
    writer.point_group.add_str(name, f"point {name.lower()}", "".join(s.ljust(width) for s in labels), width,
                               len(labels))


def motive_csv_to_c3d(csv_path: Path, c3d_path: Path, *, up_axis: str = "y") -> Path:
    """The same take as a C3D in millimetres; frames 0.. become 1.. (C3D counts from 1).

    Motive's Y-up axes are kept, or turned Z-up as a Vicon lab frame with ``up_axis="z"``.
    """
    take = read_motive_csv(csv_path)
    xyz = np.stack([m.xyz for m in take.markers], axis=1) * 1000.0
    if up_axis == "z":
        xyz = xyz @ up_axis_rotation("y").T
    return write_c3d(c3d_path, [m.key for m in take.markers], xyz, rate=take.frame_rate, unit="mm",
                     first_frame=int(take.frame[0]) + 1)


# -- editing the parameter section of a written file -------------------------------------

def find_parameter(data: bytes, group: str, name: str) -> tuple[int, int]:
    """(offset of the parameter's name, offset of its value bytes) in a C3D file."""
    position = (data[0] - 1) * 512 + 4
    groups, found = {}, []
    while True:
        chars, group_id = struct.unpack_from("bb", data, position)
        if chars == 0 or group_id == 0:
            break
        label = data[position + 2: position + 2 + abs(chars)].decode()
        next_offset = position + 2 + abs(chars)
        step, = struct.unpack_from("<h", data, next_offset)
        if group_id < 0:
            groups[-group_id] = label
        else:
            dims = data[next_offset + 3]
            found.append((group_id, label, position + 2, next_offset + 4 + dims))
        if step == 0:
            break
        position = next_offset + step
    for group_id, label, name_at, value_at in found:
        if groups.get(group_id) == group and label == name:
            return name_at, value_at
    raise KeyError(f"{group}:{name}")


def rename_parameter(data: bytes, group: str, name: str, new_name: str) -> bytes:
    assert len(new_name) == len(name)
    name_at, _ = find_parameter(data, group, name)
    return data[:name_at] + new_name.encode() + data[name_at + len(name):]


def set_parameter_bytes(data: bytes, group: str, name: str, value: bytes) -> bytes:
    _, value_at = find_parameter(data, group, name)
    return data[:value_at] + value + data[value_at + len(value):]


def set_header_word(data: bytes, word: int, value: int) -> bytes:
    """Header 16-bit word (1-based, as the C3D manual numbers them)."""
    at = 2 * (word - 1)
    return data[:at] + struct.pack("<H", value) + data[at + 2:]
