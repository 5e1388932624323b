"""A streaming reader for Xsens MVNX files (versions 3 and 4).

The file is fed to an ``xml.etree.ElementTree.XMLPullParser`` (the machinery
behind ``iterparse``) one line at a time, so every event knows the line it
came from and the tree never holds more than one frame: each finished frame is
converted to numbers and removed from its parent.  Memory therefore stays
bounded by the numeric arrays, not by the XML.

What the reader accepts, because real exports do it:

* any XML namespace (MVN writes ``http://www.xsens.com/mvn/mvnx``) or none;
* a missing XML declaration, comments, a commented-out DOCTYPE;
* attributes and elements it does not know (ignored; unknown numeric frame
  streams are kept under their own name);
* the calibration frames ``identity``, ``tpose``, ``tpose-isb`` (no ``index``):
  kept apart in ``calibration_frames``, never mixed with the recording;
* any subset of the per-frame streams.

Time comes from ``index / frameRate``; the ``time`` attribute is whole
milliseconds with 16/17 ms jitter at 60 Hz and is not used.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mcplan.errors import InputError

# Values per segment / sensor / joint of the streams MVN documents.
SEGMENT_STREAMS = {"orientation": 4, "position": 3, "velocity": 3, "acceleration": 3,
                   "angularVelocity": 3, "angularAcceleration": 3}
SENSOR_STREAMS = {"sensorFreeAcceleration": 3, "sensorMagneticField": 3, "sensorOrientation": 4}
JOINT_STREAMS = {"jointAngle": 3, "jointAngleXZY": 3}
ERGO_STREAMS = {"jointAngleErgo": 3, "jointAngleErgoXZY": 3}
KNOWN_STREAMS = {"centerOfMass", "footContacts", *SEGMENT_STREAMS, *SENSOR_STREAMS, *JOINT_STREAMS, *ERGO_STREAMS}
NORMAL_FRAME_TYPE = "normal"

_BLOCK_FRAMES = 1024  # frames per numeric block while reading (blocks are joined at the end)


class SegmentRecording:
    """What a suit recording offers the stage (an MVNX here, a BVH in stages/ingest/bvh.py): frames, their
    times and per-segment streams stored flat as (n, n_segments * k) under ``streams``."""

    @property
    def n_frames(self) -> int:
        return int(self.frame_index.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        return self.frame_index / self.frame_rate

    def segment_stream(self, name: str) -> np.ndarray | None:
        """A segment stream as (n, n_segments, k), or None when the file does not have it."""
        values = self.streams.get(name)
        if values is None:
            return None
        return values.reshape(values.shape[0], len(self.segments), -1)


@dataclass
class MvnxRecording(SegmentRecording):
    """What an MVNX file holds, as arrays.  Positions in m, angles in degrees (as MVNX stores them)."""

    path: Path
    mvnx_version: str
    mvn_version: str
    frame_rate: float                        # Hz
    configuration: str
    segments: list[str]                      # in file order, the column order of segment streams
    segment_points: dict[str, dict[str, list[float]]]  # segment -> point label -> position in segment frame, m
    sensors: list[str]
    joints: list[str]
    ergo_joints: list[str]
    foot_contacts: list[str]                 # labels of the footContacts values
    frame_index: np.ndarray                  # (n,) int64, the normal frames' ``index``
    frame_line: np.ndarray                   # (n,) int64, line of each normal frame's end tag (for messages)
    streams: dict[str, np.ndarray]           # name -> (n, width) float64
    calibration_frames: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    ignored_elements: list[str] = field(default_factory=list)



def _local(tag: str) -> str:
    """Tag without its namespace: '{http://www.xsens.com/mvn/mvnx}frame' -> 'frame'."""
    return tag.rsplit("}", 1)[-1]


class _Blocks:
    """Rows of one stream gathered in fixed-size blocks (no per-frame Python lists of floats)."""

    def __init__(self, width: int):
        self.width = width
        self.blocks: list[np.ndarray] = []
        self.fill = _BLOCK_FRAMES

    def append(self, row: np.ndarray) -> None:
        if self.fill == _BLOCK_FRAMES:
            self.blocks.append(np.empty((_BLOCK_FRAMES, self.width)))
            self.fill = 0
        self.blocks[-1][self.fill] = row
        self.fill += 1

    def array(self) -> np.ndarray:
        if not self.blocks:
            return np.empty((0, self.width))
        self.blocks[-1] = self.blocks[-1][: self.fill]
        return np.concatenate(self.blocks)


class _Reader:
    def __init__(self, path: Path, streams):
        self.path = path
        self.wanted = None if streams is None else set(streams)
        self.line = 0
        self.root_seen = False
        self.header: dict = {"segments": [], "segment_points": {}, "sensors": [], "joints": [],
                             "ergo_joints": [], "foot_contacts": [], "mvn_version": "", "mvnx_version": ""}
        self.subject_attrib: dict | None = None
        self.frames_attrib: dict = {}
        self.frames_parent: ET.Element | None = None
        self.current_segment: str | None = None
        self.blocks: dict[str, _Blocks] = {}
        self.index: list[int] = []
        self.lines: list[int] = []
        self.calibration: dict[str, dict[str, np.ndarray]] = {}
        self.ignored: set[str] = set()
        self.expected: dict[str, int] | None = None
        self.frame_line_start = 0
        self.stack: list[str] = []

    # -- errors ----------------------------------------------------------------
    def fail(self, cause: str, *, line: int | None = None, frame: int | None = None):
        raise InputError(cause, file=self.path, line=self.line if line is None else line, frame=frame)

    # -- the pull loop ---------------------------------------------------------
    def read(self) -> MvnxRecording:
        parser = ET.XMLPullParser(events=("start", "end"))
        try:
            with open(self.path, "rb") as fh, warnings.catch_warnings():
                warnings.simplefilter("error", DeprecationWarning)  # np.fromstring stopping at a bad token
                for raw_line in fh:
                    self.line += 1
                    parser.feed(raw_line)
                    for event, elem in parser.read_events():
                        self._event(event, elem)
                parser.close()
                for event, elem in parser.read_events():
                    self._event(event, elem)
        except ET.ParseError as exc:
            line, column = exc.position
            reason = str(exc).split(":")[0]
            raise InputError(f"not a well-formed MVNX/XML file ({reason}, column {column})",
                             file=self.path, line=line) from None
        except LookupError as exc:  # an XML declaration naming an encoding Python does not know
            raise InputError(f"not a readable MVNX/XML file ({exc})", file=self.path, line=self.line) from None
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror or exc}", file=self.path) from None
        return self._finish()

    def _event(self, event: str, elem: ET.Element) -> None:
        tag = _local(elem.tag)
        if event == "start":
            self._start(tag, elem)
            self.stack.append(tag)
        else:
            self.stack.pop()
            self._end(tag, elem)

    def _start(self, tag: str, elem: ET.Element) -> None:
        if not self.root_seen:
            if tag != "mvnx":
                self.fail(f"root element is <{tag}>, expected <mvnx> (not an MVNX file)")
            self.root_seen = True
            self.header["mvnx_version"] = elem.get("version", "")
            return
        parent = self.stack[-1] if self.stack else ""
        if tag == "subject" and self.subject_attrib is None:
            self.subject_attrib = dict(elem.attrib)
        elif tag == "segment" and parent == "segments":
            label = elem.get("label")
            if not label:
                self.fail("<segment> without a label")
            self.header["segments"].append(label)
            self.header["segment_points"][label] = {}
            self.current_segment = label
        elif tag == "frames":
            self.frames_attrib = dict(elem.attrib)
            self.frames_parent = elem
        elif tag == "frame":
            self.frame_line_start = self.line

    def _end(self, tag: str, elem: ET.Element) -> None:
        parent = self.stack[-1] if self.stack else ""
        if tag == "mvn" and parent == "mvnx":
            self.header["mvn_version"] = elem.get("version", "")
        elif tag == "point" and self.current_segment is not None:
            pos = elem.find("{*}pos_b")  # any namespace, or none
            if pos is not None and elem.get("label"):
                values = self._numbers(pos.text or "", "pos_b")
                if values.size == 3:
                    self.header["segment_points"][self.current_segment][elem.get("label")] = values.tolist()
        elif tag == "segment" and parent == "segments":
            self.current_segment = None
        elif tag == "sensor" and parent == "sensors":
            self.header["sensors"].append(elem.get("label", ""))
        elif tag == "joint" and parent == "joints":
            self.header["joints"].append(elem.get("label", ""))
        elif tag == "ergonomicJointAngle":
            self.header["ergo_joints"].append(elem.get("label", ""))
        elif tag == "contactDefinition":
            self.header["foot_contacts"].append(elem.get("label", ""))
        elif tag == "frame" and parent == "frames":
            self._frame(elem)
            self.frames_parent.remove(elem)  # keep the tree one frame deep

    # -- frames ----------------------------------------------------------------
    def _check_header(self) -> None:
        """Once, at the first frame: the counts the file declares must match what it lists."""
        if self.subject_attrib is None:
            self.fail("no <subject> before the first <frame>")
        n_segments = len(self.header["segments"])
        if n_segments == 0:
            self.fail("no <segment> definitions before the first <frame>")
        counts = {"segmentCount": n_segments, "jointCount": len(self.header["joints"]),
                  "sensorCount": len(self.header["sensors"])}
        for source, attrib in (("<subject>", self.subject_attrib), ("<frames>", self.frames_attrib)):
            for key, have in counts.items():
                declared = attrib.get(key)
                if declared is None or (have == 0 and key != "segmentCount"):
                    continue  # joints and sensors may be declared without being listed
                try:
                    declared_n = int(declared)
                except ValueError:
                    self.fail(f"{source} {key}='{declared}' is not an integer")
                if declared_n != have:
                    what = "segment count mismatch" if key == "segmentCount" else f"{key} mismatch"
                    self.fail(f"{what}: {source} declares {key}={declared_n} but the file defines {have}")
        # values per frame of the streams whose items the header lists; other streams need only be consistent
        per_item = [(SEGMENT_STREAMS, n_segments), (SENSOR_STREAMS, len(self.header["sensors"])),
                    (JOINT_STREAMS, len(self.header["joints"])), (ERGO_STREAMS, len(self.header["ergo_joints"]))]
        expected = {name: k * n for streams, n in per_item if n for name, k in streams.items()}
        if self.header["foot_contacts"]:
            expected["footContacts"] = len(self.header["foot_contacts"])
        self.expected = expected

    def _frame(self, elem: ET.Element) -> None:
        if self.expected is None:
            self._check_header()
        frame_type = elem.get("type", NORMAL_FRAME_TYPE)
        index_text = elem.get("index")
        is_normal = frame_type == NORMAL_FRAME_TYPE
        frame_no = None
        if is_normal:
            if index_text is None:
                self.fail("normal <frame> without an 'index' attribute", line=self.frame_line_start)
            try:
                frame_no = int(index_text)
            except ValueError:
                self.fail(f"frame index '{index_text}' is not an integer", line=self.frame_line_start)
            if self.index and frame_no <= self.index[-1]:
                self.fail(f"inconsistent frame numbering: index {frame_no} follows {self.index[-1]}",
                          line=self.frame_line_start, frame=frame_no)
        values = {}
        for child in elem:
            name = _local(child.tag)
            if self.wanted is not None and name not in self.wanted:
                continue
            row = self._stream(name, child.text or "", frame_no, frame_type)
            if row is not None:
                values[name] = row
        if not is_normal:
            self.calibration.setdefault(frame_type, values)
            return
        for name, row in values.items():
            blocks = self.blocks.get(name)
            if blocks is None:
                if self.index:  # a stream that starts late would leave earlier frames without it
                    self.fail(f"stream <{name}> first appears in frame {frame_no}, not in the first frame",
                              line=self.frame_line_start, frame=frame_no)
                blocks = self.blocks[name] = _Blocks(row.size)
            elif row.size != blocks.width:
                self.fail(f"wrong value count in <{name}>: {row.size} values, earlier frames have "
                          f"{blocks.width}", line=self.frame_line_start, frame=frame_no)
            blocks.append(row)
        missing = [name for name in self.blocks if name not in values]
        if missing:
            self.fail(f"frame lacks stream <{missing[0]}> that earlier frames have",
                      line=self.frame_line_start, frame=frame_no)
        self.index.append(frame_no)
        self.lines.append(self.frame_line_start)

    def _stream(self, name: str, text: str, frame_no, frame_type) -> np.ndarray | None:
        known = name in self.expected or name in KNOWN_STREAMS
        where = "" if frame_no is not None else f" of the {frame_type} frame"  # a normal frame's number is in the message
        try:
            row = self._numbers(text, name)
        except InputError as exc:
            if not known:
                self.ignored.add(name)  # an element we do not know and that is not numbers: not ours
                return None
            raise InputError(f"{exc.cause}{where}", file=self.path, line=exc.line, frame=frame_no) from None
        if not known and row.size == 0:
            self.ignored.add(name)
            return None
        want = self.expected.get(name)
        if want is not None and row.size != want:
            self.fail(f"wrong value count in <{name}>{where}: {row.size} values, expected {want}",
                      line=self.frame_line_start, frame=frame_no)
        if frame_no is None and not np.all(np.isfinite(row)):  # normal frames are checked in bulk at the end
            self._non_finite(name, row, where, frame_no)
        return row

    def _non_finite(self, name, row, where, frame_no, line=None):
        bad = int(np.flatnonzero(~np.isfinite(row))[0])
        self.fail(f"non-finite value '{row[bad]}' in <{name}> (value {bad + 1}){where}",
                  line=self.frame_line_start if line is None else line, frame=frame_no)

    def _check_finite(self, streams: dict[str, np.ndarray]) -> None:
        """NaN / inf anywhere: name the first frame that has one."""
        for name, values in streams.items():
            bad_rows = np.flatnonzero(~np.all(np.isfinite(values), axis=1))
            if len(bad_rows):
                r = int(bad_rows[0])
                self._non_finite(name, values[r], "", int(self.index[r]), line=int(self.lines[r]))

    def _numbers(self, text: str, name: str) -> np.ndarray:
        """Whitespace-separated numbers; numpy parses the whole string in C."""
        if not text.strip():
            return np.empty(0)  # np.fromstring would return [-1.] for blank text
        try:
            return np.fromstring(text, sep=" ")
        except (ValueError, DeprecationWarning):  # numpy < 2.3 warns (turned into an error in read())
            pass
        for position, token in enumerate(text.split()):  # slow path, only to name the bad value
            try:
                float(token)
            except ValueError:
                raise InputError(f"non-numeric value '{token[:20]}' in <{name}> (value {position + 1})",
                                 file=self.path, line=self.line) from None
        raise InputError(f"unreadable numbers in <{name}>", file=self.path, line=self.line)

    def _finish(self) -> MvnxRecording:
        if not self.root_seen:
            self.fail("empty file (no <mvnx> element)")
        if self.subject_attrib is None:
            self.fail("no <subject> element")
        rate_text = self.subject_attrib.get("frameRate")
        try:
            frame_rate = float(rate_text)
        except (TypeError, ValueError):
            self.fail(f"<subject> frameRate is missing or not a number ({rate_text!r})")
        if not (np.isfinite(frame_rate) and frame_rate > 0):
            self.fail(f"<subject> frameRate must be positive, got {rate_text}")
        if self.expected is None:
            self._check_header()
        streams = {name: blocks.array() for name, blocks in self.blocks.items()}
        self._check_finite(streams)
        return MvnxRecording(
            path=self.path, mvnx_version=self.header["mvnx_version"], mvn_version=self.header["mvn_version"],
            frame_rate=frame_rate, configuration=self.subject_attrib.get("configuration", ""),
            segments=self.header["segments"], segment_points=self.header["segment_points"],
            sensors=self.header["sensors"], joints=self.header["joints"], ergo_joints=self.header["ergo_joints"],
            foot_contacts=self.header["foot_contacts"],
            frame_index=np.asarray(self.index, dtype=np.int64), frame_line=np.asarray(self.lines, dtype=np.int64),
            streams=streams,
            calibration_frames=self.calibration, ignored_elements=sorted(self.ignored))


def read_mvnx(path, streams=None) -> MvnxRecording:
    """Read an MVNX file.  ``streams``: names of the per-frame streams to keep (default: all)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    return _Reader(path, streams).read()
