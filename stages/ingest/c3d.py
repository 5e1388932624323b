"""A reader for C3D files (Vicon Nexus, OptiTrack Motive and other C3D writers).

The file is parsed by the ``c3d`` package (pure Python: a corrupt file raises
an exception that becomes an InputError; a compiled reader may crash or hang
on a truncated parameter section).  The result is the same ``MotiveTake`` the
Motive CSV reader returns, so the ingest stage treats both alike.  How the
C3D conventions map onto it:

* Points: POINT:USED points, named by POINT:LABELS, then LABELS2, LABELS3, ...
  (writers continue past 255 labels that way), surrounding spaces removed.
  A point without a label (empty, or beyond the last label) is called
  ``Unlabeled <n>`` (n = its 1-based point number), Motive's naming for
  unlabelled markers.  A name used by several points becomes
  ``<name> [<n>]`` for each of them (once more if that is taken too), so
  columns are unique and do not depend on which point comes first.  The
  marker ``id`` is the point number.
* Model outputs that writers store as points (Vicon: the labels listed in
  POINT:ANGLES, FORCES, MOMENTS, POWERS, SCALARS) are not positions: they are
  left out of the markers and listed in ``ignored_columns`` as
  ``Angle/<label>`` etc.  POINT:MODELED_MARKERS are positions and kept.
* Missing samples: a negative residual is C3D's "invalid point"; older
  writers leave the coordinates at exactly (0, 0, 0) instead.  Both, and any
  non-finite coordinate, become NaN in that frame: never a dropped frame.
* Units: POINT:UNITS (mm, cm or m) converted to metres; the axes stay the
  file's (see ``frames.up_axis_rotation``).  C3D has no standard up axis;
  Vicon's lab frame is Z-up, so the default is ``z``: scene.yaml
  ``human.optitrack.up_axis`` (or ``mcplan ingest --up-axis``) overrides it,
  e.g. ``y`` for a Y-up Motive export.
* Frames: numbered from TRIAL:ACTUAL_START_FIELD (else the header's first
  frame), as the file numbers them: 1 for the first frame of a capture, and
  a trial cut from frame 50 has frames 50, 51, ...  Time is
  (frame - 1) / POINT:RATE: the capture's first frame is at 0 s, as Motive's
  CSV time is Frame / Export Frame Rate with frames counted from 0.  So the
  same take exported as CSV and as C3D gets the same times (Motive frame k
  is C3D frame k + 1), and a cut trial keeps its place on the capture's clock
  (frame 50 at 0.49 s at 100 Hz).
"""

from __future__ import annotations

import io
import struct
import warnings
from collections import Counter
from pathlib import Path

import c3d
import numpy as np

from mcplan.errors import InputError
from stages.ingest.motive import MotiveMarker, MotiveTake

C3D_MAGIC = 0x50              # byte 2 of every C3D file
BLOCK = 512                   # C3D sections are 512-byte blocks
UNITS_TO_M = {"mm": 1e-3, "millimeters": 1e-3, "millimetres": 1e-3, "cm": 1e-2, "centimeters": 1e-2,
              "centimetres": 1e-2, "m": 1.0, "meters": 1.0, "metres": 1.0}
NON_POSITION_GROUPS = {"ANGLES": "Angle", "FORCES": "Force", "MOMENTS": "Moment", "POWERS": "Power",
                       "SCALARS": "Scalar"}
DEFAULT_UP_AXIS = "z"
FIRST_CAPTURE_FRAME = 1       # C3D numbers a capture's frames from 1


def read_c3d(path) -> MotiveTake:
    """Read a C3D file's labelled points (positions in m, the file's axes) as a take."""
    path = Path(path)
    data = _read_bytes(path)
    _check_header(path, data)
    reader = _open(path, data)
    rate = _point_rate(path, reader)
    unit, scale = _length_unit(path, reader)
    labels = _point_labels(path, reader)
    frames, points = _read_points(path, reader)
    markers, ignored = _markers(path, reader, labels, points, scale)
    time_s = (frames - FIRST_CAPTURE_FRAME) / rate  # C3D has no time column of its own
    return MotiveTake(path=path, metadata=_metadata(reader, labels, rate, unit), format_version="C3D",
                      frame_rate=rate, length_unit=unit, frame=frames, time_column_s=time_s, timecode=None,
                      markers=markers, rigid_bodies=[], ignored_columns=ignored, encoding="binary",
                      default_up_axis=DEFAULT_UP_AXIS, frame_at_time_zero=FIRST_CAPTURE_FRAME)


# -- the file as bytes ----------------------------------------------------------------

def _read_bytes(path: Path) -> bytes:
    if not path.is_file():
        raise InputError("file not found", file=path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=path) from None


def _check_header(path: Path, data: bytes) -> None:
    """The header's own checks, so that the parser never seeks outside the file."""
    if len(data) < BLOCK:
        raise InputError(f"not a C3D file: {len(data)} bytes, shorter than the 512-byte header", file=path)
    if data[1] != C3D_MAGIC:
        raise InputError(f"not a C3D file: byte 2 is 0x{data[1]:02x}, a C3D header has 0x50", file=path)
    parameter_block = data[0]
    if parameter_block < 2:
        raise InputError(f"corrupt header: the parameter section pointer is block {parameter_block}, "
                         "but block 1 is the header", file=path)
    start = (parameter_block - 1) * BLOCK
    if start + 4 > len(data):
        raise InputError(f"the parameter section (block {parameter_block}) lies beyond the end of the file "
                         f"({len(data)} bytes): truncated file or corrupt header", file=path)
    blocks, processor = data[start + 2], data[start + 3]
    if processor not in (84, 85, 86):  # Intel, DEC, MIPS
        raise InputError(f"the parameter section at block {parameter_block} has processor type {processor} "
                         "(expected 84, 85 or 86): corrupt parameter pointer or not a C3D file", file=path)
    if start + blocks * BLOCK > len(data):
        raise InputError(f"the file ({len(data)} bytes) ends inside its parameter section (blocks {parameter_block}"
                         f"..{parameter_block + blocks - 1}): truncated file", file=path)


def _open(path: Path, data: bytes):
    """The library's reader over the header and parameter section; its complaints become InputErrors."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # notes such as "no analog data" are not errors
        try:
            return c3d.Reader(io.BytesIO(data))
        except Exception as exc:  # the library signals a bad file with assorted exception types
            raise InputError(f"unreadable C3D header or parameter section ({_describe(exc)})", file=path) from None


def _describe(exc: Exception) -> str:
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, struct.error):
        text = f"the parameter section ends early: {text}"
    return " ".join(text.split())[:200]


# -- parameters ----------------------------------------------------------------------

def _param(reader, name: str):
    try:
        return reader.get(name)
    except (KeyError, AttributeError, ValueError):
        return None


def _point_rate(path: Path, reader) -> float:
    param = _param(reader, "POINT:RATE")
    if param is None:
        raise InputError("no POINT:RATE parameter (the frame rate is unknown)", file=path)
    try:
        rate = float(param.float_value)
    except (ValueError, struct.error, TypeError):
        raise InputError("POINT:RATE is not a number", file=path) from None
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"POINT:RATE must be a positive frame rate, got {rate:g}", file=path)
    return rate


def _string(reader, name: str) -> str | None:
    param = _param(reader, name)
    if param is None:
        return None
    try:
        return " ".join(str(s).strip() for s in param.string_array if str(s).strip())
    except (ValueError, struct.error, TypeError, IndexError):
        return None


def _length_unit(path: Path, reader) -> tuple[str, float]:
    unit = _string(reader, "POINT:UNITS")
    if unit is None:
        raise InputError("no POINT:UNITS parameter (the length unit is unknown)", file=path)
    scale = UNITS_TO_M.get(unit.lower())
    if scale is None:
        raise InputError(f"POINT:UNITS '{unit[:20]}' is not a length unit (expected mm, cm or m)", file=path)
    return unit, scale


def _label_list(reader, name: str) -> list[str] | None:
    param = _param(reader, name)
    if param is None:
        return None
    try:
        return [str(s).replace("\x00", "").strip() for s in np.ravel(param.string_array)]
    except (ValueError, struct.error, TypeError, IndexError):
        return None


def _point_labels(path: Path, reader) -> list[str]:
    """One label per used point: LABELS, LABELS2, LABELS3, ... in order, '' where none is given."""
    try:
        used = int(reader.point_used)
    except (ValueError, struct.error, TypeError, IndexError):
        raise InputError("unreadable POINT:USED parameter", file=path) from None
    if used <= 0:
        raise InputError("the file holds no 3D points (POINT:USED is 0)", file=path)
    labels, part = [], 1
    while len(labels) < used:
        name = "POINT:LABELS" if part == 1 else f"POINT:LABELS{part}"
        more = _label_list(reader, name)
        if more is None:
            break
        labels += more
        part += 1
    labels = (labels + [""] * used)[:used]
    if not any(labels):
        raise InputError(f"no labelled markers: POINT:LABELS is missing or empty for all {used} points", file=path)
    return labels


def _metadata(reader, labels, rate, unit) -> dict[str, str]:
    meta = {"POINT:USED": str(len(labels)), "POINT:RATE": f"{rate:g}", "POINT:UNITS": unit}
    for name in ("MANUFACTURER:COMPANY", "MANUFACTURER:SOFTWARE", "POINT:X_SCREEN", "POINT:Y_SCREEN"):
        value = _string(reader, name)
        if value:
            meta[name] = value
    return meta


# -- data ---------------------------------------------------------------------------------

def _read_points(path: Path, reader) -> tuple[np.ndarray, np.ndarray]:
    """Frame numbers (n,) and points (n, points, 5: x y z residual cameras), every frame the header promises."""
    first, expected = _frame_range(path, reader)
    frames = np.zeros(expected, dtype=np.int64)
    points = np.zeros((expected, int(reader.point_used), 5), dtype=np.float32)
    count = 0
    with warnings.catch_warnings():
        # the library warns (and stops) at the end of the file; the frame count below says whether it was early
        warnings.simplefilter("ignore")
        try:
            for number, values, _ in reader.read_frames(copy=False):
                if count == expected:
                    break
                frames[count], points[count] = number, values
                count += 1
        except Exception as exc:  # a damaged data section
            raise InputError(f"unreadable point data ({_describe(exc)})", file=path, frame=first + count) from None
    if count < expected:
        raise InputError(f"the data section ends after {count} of {expected} frames (truncated file)",
                         file=path, frame=first + count)
    return frames, points


def _frame_range(path: Path, reader) -> tuple[int, int]:
    try:
        first, count = int(reader.first_frame), int(reader.frame_count)
    except (ValueError, struct.error, TypeError, IndexError):
        raise InputError("unreadable first / last frame (header or TRIAL parameters)", file=path) from None
    if count <= 0:
        raise InputError(f"the file has no frames (first frame {first}, last frame {int(reader.last_frame)})",
                         file=path)
    return first, count


def _markers(path: Path, reader, labels, points, scale) -> tuple[list[MotiveMarker], list[str]]:
    kinds = _non_position_labels(reader)
    markers, ignored = [], []
    keys = _unique_keys(labels)
    modeled = set(_label_list(reader, "POINT:MODELED_MARKERS") or ())
    for n, (label, key) in enumerate(zip(labels, keys)):
        if label and label in kinds:
            ignored.append(f"{kinds[label]}/{label}")
            continue
        kind = "Modeled Marker" if label in modeled else "Marker"
        name = label or key
        markers.append(MotiveMarker(key, kind, name, str(n + 1), _positions_m(points[:, n], scale)))
    if not markers:
        raise InputError(f"no marker positions: all {len(labels)} points are model outputs "
                         f"({', '.join(sorted(set(kinds.values())))})", file=path)
    return markers, ignored


def _non_position_labels(reader) -> dict[str, str]:
    kinds = {}
    for group, kind in NON_POSITION_GROUPS.items():
        for label in _label_list(reader, f"POINT:{group}") or ():
            if label:
                kinds.setdefault(label, kind)
    return kinds


def _unique_keys(labels: list[str]) -> list[str]:
    """Column keys: the label; 'Unlabeled <n>' for none; '<label> [<n>]' for a label several points share."""
    keys = [label or f"Unlabeled {n}" for n, label in enumerate(labels, start=1)]
    # twice: a renamed key may meet a label that was written that way in the file ("A" twice and "A [2]")
    for _ in range(2):
        uses = Counter(keys)
        keys = [f"{key} [{n}]" if uses[key] > 1 else key for n, key in enumerate(keys, start=1)]
    return keys


def _positions_m(point: np.ndarray, scale: float) -> np.ndarray:
    """(n, 5) library rows -> (n, 3) metres, NaN where the point is invalid in that frame."""
    xyz = point[:, :3].astype(np.float64) * scale
    invalid = (point[:, 3] < 0) | ~np.all(np.isfinite(xyz), axis=1) | np.all(xyz == 0.0, axis=1)
    xyz[invalid] = np.nan
    return xyz
