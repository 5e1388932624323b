"""A reader for OptiTrack Motive CSV exports (format versions 1.21 to 1.25).

Layout of an export, as Motive writes it::

    Format Version,1.23,Take Name,...,Export Frame Rate,120.0,...,Length Units,Millimeters,...
    <blank line>
    ,Type,Marker,Marker,Marker,Rigid Body,...          (row labels may be empty: ",,Marker,...")
    ,Name,LHand,LHand,LHand,Table,...
    ,ID,1,1,1,2,...                                    (an optional Parent row)
    ,,Position,Position,Position,Rotation,...
    Frame,Time (Seconds),X,Y,Z,X,...                   (an optional TimeCode column after Time)
    0,0.000000,12.1,1021.3,...

Columns are identified by Type + Name + ID (the same name can appear under
two types), then by quantity (Rotation / Position / ...) and axis.  Blank
cells are missing samples; a whole column may be blank; an export with no data
columns at all is valid and yields an empty table.  Lengths are converted to
metres; the axes stay Motive's (see ``frames.up_axis_rotation`` for Z-up).
Time comes from Frame / Export Frame Rate (the Time column is rounded).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from mcplan.errors import InputError

UNITS_TO_M = {"meters": 1.0, "millimeters": 1e-3, "centimeters": 1e-2}
HEADER_LABELS = ("Type", "Name", "ID", "Parent")
MARKER_TYPES = ("Marker", "Rigid Body Marker", "Bone Marker")
BODY_TYPES = ("Rigid Body", "Bone")


@dataclass
class MotiveMarker:
    key: str            # unique name in the tables: the Motive name, or "Name [Type]" when ambiguous
    type: str
    name: str
    id: str
    xyz: np.ndarray     # (n, 3) m, NaN where missing
    quality: np.ndarray | None = None  # Motive's marker quality (Rigid Body Marker), when exported

    @property
    def valid(self) -> np.ndarray:
        return np.all(np.isfinite(self.xyz), axis=1)


@dataclass
class MotiveRigidBody:
    key: str
    type: str
    name: str
    id: str
    xyz: np.ndarray     # (n, 3) m
    quat_wxyz: np.ndarray  # (n, 4), from Motive's X,Y,Z,W
    error_m: np.ndarray | None = None

    @property
    def valid(self) -> np.ndarray:
        return np.all(np.isfinite(self.xyz), axis=1) & np.all(np.isfinite(self.quat_wxyz), axis=1)


@dataclass
class MotiveTake:
    path: Path
    metadata: dict[str, str]
    format_version: str
    frame_rate: float               # Hz, Export Frame Rate
    length_unit: str
    frame: np.ndarray               # (n,) int64
    time_column_s: np.ndarray       # (n,) the file's own (rounded) Time column
    timecode: list[str] | None
    markers: list[MotiveMarker]
    rigid_bodies: list[MotiveRigidBody]
    ignored_columns: list[str] = field(default_factory=list)  # Type/Name the reader does not use
    encoding: str = "utf-8"         # "latin-1" when the file was not valid UTF-8 (a recovered export)
    default_up_axis: str = "y"      # the up axis when neither scene.yaml nor --up-axis names one (Motive: Y-up)
    frame_at_time_zero: int = 0     # the frame number taken at time 0 (Motive counts from 0, C3D from 1)

    @property
    def n_frames(self) -> int:
        return int(self.frame.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        return (self.frame - self.frame_at_time_zero) / self.frame_rate

    def marker(self, name: str) -> MotiveMarker | None:
        for marker in self.markers:
            if marker.key == name or marker.name == name:
                return marker
        return None


class _Csv:
    def __init__(self, path: Path):
        self.path = path
        self.encoding = "utf-8"

    def fail(self, cause: str, line: int | None = None, frame: int | None = None):
        raise InputError(cause, file=self.path, line=line, frame=frame)

    def read(self) -> MotiveTake:
        raw = self._text()
        lines = raw.splitlines()
        if not lines or not lines[0].strip():
            self.fail("empty file (no Motive metadata line)", line=1)
        metadata = self._metadata(lines[0])
        frame_row = self._frame_row_index(lines)
        header = [(i + 1, self._cells(lines[i])) for i in range(1, frame_row) if lines[i].strip(", \t")]
        quantity_row = header.pop()[1] if header and _row_label(header[-1][1]) is None else []
        labelled = self._label_rows(header)
        frame_cells = self._cells(lines[frame_row])
        width = len(frame_cells)
        n_lead = self._lead_columns(frame_cells, frame_row)
        columns = self._columns(labelled, quantity_row, frame_cells, n_lead, width, frame_row)
        data_lines = lines[frame_row + 1:]
        while data_lines and not data_lines[-1].strip():
            data_lines.pop()
        return self._assemble(metadata, columns, data_lines, frame_cells, n_lead, frame_row + 2)

    # -- text and metadata -----------------------------------------------------
    def _text(self) -> str:
        try:
            data = self.path.read_bytes()
        except OSError as exc:
            self.fail(f"cannot read: {exc.strerror or exc}")
        if b"\x00" in data:
            self.fail("binary data, not a Motive CSV text export", line=data[: data.index(b"\x00")].count(b"\n") + 1)
        try:
            return data.decode("utf-8-sig")
        except UnicodeDecodeError:
            # Motive on a Windows machine may write the take name in the local code page:
            # read it as Latin-1 (every byte is a character) and say so in the take.
            self.encoding = "latin-1"
            return data.decode("latin-1")

    def _cells(self, line: str) -> list[str]:
        return next(csv.reader([line]), [])

    def _metadata(self, line: str) -> dict[str, str]:
        cells = self._cells(line)
        if not cells or cells[0].strip() != "Format Version":
            self.fail(f"not a Motive CSV export: line 1 starts with '{cells[0][:30] if cells else ''}', "
                      "expected 'Format Version'", line=1)
        if len(cells) % 2:
            cells.append("")
        meta = {cells[i].strip(): cells[i + 1].strip() for i in range(0, len(cells), 2) if cells[i].strip()}
        return meta

    def _frame_row_index(self, lines: list[str]) -> int:
        for i, line in enumerate(lines[1:40], start=1):
            if line.split(",", 1)[0].strip() == "Frame":
                return i
        self.fail("no 'Frame,Time,...' header row in the first 40 lines (header only or not a Motive export)",
                  line=min(len(lines), 40))

    # -- header rows -----------------------------------------------------------
    def _label_rows(self, rows) -> dict[str, tuple[int, list[str]]]:
        """Type / Name / ID / Parent rows, labelled in column 0 or 1, or (format 1.21) unlabelled in order."""
        labelled, unlabelled = {}, []
        for line_no, cells in rows:
            label = _row_label(cells)
            if label:
                if label in labelled:
                    self.fail(f"header row '{label}' appears twice", line=line_no)
                labelled[label] = (line_no, cells)
            else:
                unlabelled.append((line_no, cells))
        for label, row in zip(("Type", "Name", "ID"), unlabelled):
            if label in labelled:
                self.fail(f"cannot tell which header row is '{label}'", line=row[0])
            labelled[label] = row
        return labelled

    def _lead_columns(self, frame_cells: list[str], frame_row: int) -> int:
        if len(frame_cells) < 2 or not frame_cells[1].strip().startswith("Time"):
            self.fail("header row must start with 'Frame,Time'", line=frame_row + 1)
        n = 2
        if len(frame_cells) > 2 and frame_cells[2].strip().lower() == "timecode":
            n = 3
        return n

    def _columns(self, labelled, quantity_row, frame_cells, n_lead, width, frame_row):
        """One (type, name, id, quantity, axis) per data column; duplicates are an error."""
        if width > n_lead and "Type" not in labelled:
            self.fail("data columns without a Type header row", line=frame_row + 1)
        for label, (line_no, cells) in labelled.items():
            if len(cells) > width and any(c.strip() for c in cells[width:]):
                self.fail(f"the {label} row has {len(cells)} cells but the Frame row has {width}", line=line_no)
        get = lambda label, j: (labelled[label][1][j].strip()  # noqa: E731
                                if label in labelled and j < len(labelled[label][1]) else "")
        columns, seen = [], {}
        for j in range(n_lead, width):
            quantity = quantity_row[j].strip() if j < len(quantity_row) else ""
            key = (get("Type", j), get("Name", j), get("ID", j), quantity, frame_cells[j].strip())
            if not key[0] or not key[1]:
                self.fail(f"data column {j + 1} has no Type or Name", line=frame_row)
            if key in seen:
                self.fail(f"duplicate column key {'/'.join(k for k in key if k)} (columns {seen[key] + 1} "
                          f"and {j + 1})", line=frame_row + 1)
            seen[key] = j
            columns.append(key)
        return columns

    # -- data ------------------------------------------------------------------
    def _data(self, data_lines: list[str], width: int, n_lead: int, first_line: int, names: list[str]):
        """The data rows as floats (n, width), blank -> NaN, plus the TimeCode strings when present.

        Every row must have exactly ``width`` cells.  pandas' C parser reads the
        numbers; only when it fails (or the text holds a literal NaN / inf) are the
        rows walked in Python, to name the offending line and column.
        """
        for offset, line in enumerate(data_lines):
            if line.count(",") != width - 1:
                self.fail(f"row has {line.count(',') + 1} cells, the header has {width} (truncated or malformed row)",
                          line=first_line + offset)
        if not data_lines:
            return np.empty((0, width)), ([] if n_lead == 3 else None)
        text = "\n".join(data_lines)
        values = None
        lowered = text.lower()
        if "nan" not in lowered and "inf" not in lowered:  # a literal NaN / inf is an error, a blank is missing
            dtypes = {j: np.float64 for j in range(width)}
            if n_lead == 3:
                dtypes[2] = str
            try:
                frame = pd.read_csv(io.StringIO(text), header=None, names=list(range(width)), dtype=dtypes,
                                    keep_default_na=False, na_values=[""], engine="c")
                timecode = frame[2].str.strip().tolist() if n_lead == 3 else None
                if n_lead == 3:
                    frame[2] = np.nan
                values = frame.to_numpy(dtype=np.float64)
            except (ValueError, pd.errors.ParserError):
                values = None
        if values is None:
            self._locate_bad_cell(data_lines, n_lead, first_line, names)
            self.fail("unreadable data rows", line=first_line)
        return values, timecode

    def _locate_bad_cell(self, data_lines, n_lead, first_line, names) -> None:
        for offset, line in enumerate(data_lines):
            for j, cell in enumerate(line.split(",")):
                cell = cell.strip()
                if not cell or (n_lead == 3 and j == 2):
                    continue
                try:
                    finite = np.isfinite(float(cell))
                except ValueError:
                    self.fail(f"non-numeric value '{cell[:20]}' in column {names[j]}", line=first_line + offset)
                if not finite:
                    self.fail(f"non-finite value '{cell[:20]}' in column {names[j]}", line=first_line + offset)

    def _assemble(self, metadata, columns, data_lines, frame_cells, n_lead, first_line) -> MotiveTake:
        rate = self._rate(metadata)
        unit, scale = self._unit(metadata)
        names = ["Frame", "Time", "TimeCode"][:n_lead] + ["/".join(k for k in key if k) for key in columns]
        values, timecode = self._data(data_lines, n_lead + len(columns), n_lead, first_line, names)
        frame = values[:, 0]
        if np.any(np.isnan(frame)):
            self.fail("blank Frame number", line=first_line + int(np.flatnonzero(np.isnan(frame))[0]))
        if np.any(frame != np.round(frame)):
            self.fail("Frame numbers must be integers", line=first_line + int(np.flatnonzero(frame != np.round(frame))[0]))
        steps = np.diff(frame)
        if np.any(steps <= 0):
            r = int(np.flatnonzero(steps <= 0)[0]) + 1
            self.fail(f"inconsistent frame numbering: frame {int(frame[r])} follows {int(frame[r - 1])}",
                      line=first_line + r, frame=int(frame[r]))
        data = values[:, n_lead:]
        markers, bodies, ignored = self._group(columns, data, scale, first_line)
        return MotiveTake(encoding=self.encoding, path=self.path, metadata=metadata, format_version=metadata.get("Format Version", ""),
                          frame_rate=rate, length_unit=unit, frame=frame.astype(np.int64),
                          time_column_s=values[:, 1], timecode=timecode, markers=markers, rigid_bodies=bodies,
                          ignored_columns=ignored)

    def _rate(self, metadata) -> float:
        for key in ("Export Frame Rate", "Capture Frame Rate"):
            if key in metadata:
                try:
                    rate = float(metadata[key])
                except ValueError:
                    self.fail(f"'{key}' is not a number: '{metadata[key]}'", line=1)
                if not (np.isfinite(rate) and rate > 0):
                    self.fail(f"'{key}' must be positive, got {metadata[key]}", line=1)
                return rate
        self.fail("no 'Export Frame Rate' in the metadata line", line=1)

    def _unit(self, metadata) -> tuple[str, float]:
        unit = metadata.get("Length Units")
        if unit is None:
            self.fail("no 'Length Units' in the metadata line", line=1)
        scale = UNITS_TO_M.get(unit.strip().lower())
        if scale is None:
            self.fail(f"unknown length unit '{unit}' (expected Meters, Millimeters or Centimeters)", line=1)
        return unit, scale

    def _group(self, columns, data, scale, first_line):
        """Columns -> markers and rigid bodies, keyed by (Type, Name, ID)."""
        entities: dict[tuple, dict] = {}
        for j, (kind, name, ident, quantity, axis) in enumerate(columns):
            entities.setdefault((kind, name, ident), {})[(quantity, axis)] = j
        names = [name for (_, name, _) in entities]
        markers, bodies, ignored = [], [], []
        for (kind, name, ident), cols in entities.items():
            key = name if names.count(name) == 1 else f"{name} [{kind}]"
            if names.count(name) > 1 and sum(1 for (k, n, _) in entities if k == kind and n == name) > 1:
                key = f"{name} [{kind} {ident}]"
            xyz = _take(data, cols, "Position", "XYZ")
            if kind in MARKER_TYPES and xyz is not None:
                quality = _take(data, cols, "Marker Quality", [""])
                markers.append(MotiveMarker(key, kind, name, ident, xyz * scale,
                                            None if quality is None else quality[:, 0]))
            elif kind in BODY_TYPES and xyz is not None:
                rot = _take(data, cols, "Rotation", "XYZW")
                if rot is None:
                    self.fail(f"{kind} '{name}' has no quaternion Rotation X,Y,Z,W columns (export with "
                              "Rotation Type Quaternion)", line=first_line - 1)
                error = _take(data, cols, "Mean Marker Error", [""])
                if error is None:
                    error = _take(data, cols, "Error Per Marker", [""])
                bodies.append(MotiveRigidBody(key, kind, name, ident, xyz * scale, rot[:, [3, 0, 1, 2]],
                                              None if error is None else error[:, 0] * scale))
            else:
                ignored.append(f"{kind}/{name}")
        return markers, bodies, ignored


def _row_label(cells: list[str]) -> str | None:
    return next((c.strip() for c in cells[:2] if c.strip() in HEADER_LABELS), None)


def _take(data: np.ndarray, cols: dict, quantity: str, axes) -> np.ndarray | None:
    if not all((quantity, a) in cols for a in axes):
        return None
    return data[:, [cols[(quantity, a)] for a in axes]]


def read_motive_csv(path) -> MotiveTake:
    """Read a Motive CSV export (positions in m, Motive's axes)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    return _Csv(path).read()
