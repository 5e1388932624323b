"""A streaming reader for BVH (Biovision hierarchy) motion files, as Xsens segments.

The file is read one line at a time: the HIERARCHY first (ROOT / JOINT /
End Site, OFFSET, CHANNELS in any order), then MOTION (``Frames:``,
``Frame Time:`` and one row of channel values per frame).  Rows are gathered
in blocks of frames; each full block goes through forward kinematics at once
and only the 23 Xsens segments' poses are kept, so memory is bounded by the
result, not by the file or by the number of BVH joints.

Forward kinematics, as BVH defines it: a joint's local rotation is the
product of its rotation channels in the order listed (intrinsic: ``Zrotation
Xrotation Yrotation`` is Rz·Rx·Ry, degrees); its local translation is its
OFFSET, except on the axes it has position channels for, whose values replace
the OFFSET there (for the usual root with ``OFFSET 0 0 0`` the two readings
agree).  ``G_joint = G_parent · R_local`` and ``p_joint = p_parent + G_parent · t_local``.

Units and axes (recorded on the result):

* Length unit: a BVH file does not say.  It is decided from the standing
  height the OFFSETs imply (the rest pose's extent along the up axis): the
  unit among m, cm, mm and inch that makes it closest to a human's 1.7 m, and
  it must then lie within 1.0–2.5 m.  ``length_unit`` overrides this.
* Up and forward: BVH is usually Y-up, facing +Z, left +X, but a file does not
  say either.  Up is the rest pose's direction from the pelvis to the head
  (or ``up_axis``), left the direction from the right to the left hip; both are
  snapped to a file axis.  The rotation to the project's frame sends forward
  (= left × up) to +x, left to +y and up to +z, a proper rotation, so
  handedness is kept; for the usual Y-up file it is (x, y, z) -> (z, x, y).
  Orientations are conjugated by the same rotation, so a segment frame at the
  rest pose is the world frame: Xsens's identity pose (x forward, y left, z up).
  That takes the rest pose to be a T-pose, as CMU, SFU, Xsens and MotionBuilder
  exports have it; another rest pose (an A-pose) is not compensated, and
  ``rest_pose_deviation_deg`` on the result says how far each limb bone is off.

The joint-name styles and their map to the Xsens segments are in
models/bvh_skeletons.yaml (loaded by ``skeleton_styles``).

Frames are the motion rows counted from 0 (the tables' ``frame`` column);
error messages name the file line and, for a motion row, that frame.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from mcplan.errors import ConfigError, InputError
from stages.ingest.mvnx import SegmentRecording

STYLES_PATH = Path(__file__).resolve().parents[2] / "models" / "bvh_skeletons.yaml"
XSENS_SEGMENTS = ("Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "RightShoulder", "RightUpperArm",
                  "RightForeArm", "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
                  "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe", "LeftUpperLeg", "LeftLowerLeg",
                  "LeftFoot", "LeftToe")
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
TYPICAL_HEIGHT_M = 1.7
PLAUSIBLE_HEIGHT_M = (1.0, 2.5)
AXES = {"x": 0, "y": 1, "z": 2}

_BLOCK_FRAMES = 1024  # frames per forward-kinematics block

# Bones of Xsens's identity pose (x forward, y left, z up): arms straight out to the
# sides, legs straight down.  The BVH rest pose is compared against them.
T_POSE_BONES = {("LeftUpperArm", "LeftForeArm"): (0, 1, 0), ("LeftForeArm", "LeftHand"): (0, 1, 0),
                ("RightUpperArm", "RightForeArm"): (0, -1, 0), ("RightForeArm", "RightHand"): (0, -1, 0),
                ("LeftUpperLeg", "LeftLowerLeg"): (0, 0, -1), ("LeftLowerLeg", "LeftFoot"): (0, 0, -1),
                ("RightUpperLeg", "RightLowerLeg"): (0, 0, -1), ("RightLowerLeg", "RightFoot"): (0, 0, -1),
                ("Pelvis", "Neck"): (0, 0, 1)}


# -- the skeleton map ---------------------------------------------------------------

@dataclass(frozen=True)
class SegmentSource:
    """Where an Xsens segment's pose comes from: a joint, or a point along its bone towards ``child``."""

    joint: str
    child: str | None = None
    at: float = 0.0


@lru_cache(maxsize=None)
def skeleton_styles(path: Path = STYLES_PATH) -> dict[str, dict[str, SegmentSource]]:
    """models/bvh_skeletons.yaml as style -> Xsens segment -> SegmentSource (the one place it is read)."""
    try:
        spec = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read the BVH skeleton map: {exc}", file=path) from None
    styles = {}
    for style, segments in (spec or {}).get("styles", {}).items():
        missing = [s for s in XSENS_SEGMENTS if s not in (segments or {})]
        if missing:
            raise ConfigError(f"style '{style}' does not map {', '.join(missing)}", file=path)
        styles[style] = {seg: _segment_source(segments[seg], style, seg, path) for seg in XSENS_SEGMENTS}
    if not styles:
        raise ConfigError("no styles defined", file=path)
    return styles


def _segment_source(value, style: str, segment: str, path) -> SegmentSource:
    if isinstance(value, str):
        return SegmentSource(value)
    if isinstance(value, dict) and isinstance(value.get("between"), list) and len(value["between"]) == 2:
        joint, child = (str(v) for v in value["between"])
        at = value.get("at")
        if isinstance(at, (int, float)) and 0.0 <= at <= 1.0:
            return SegmentSource(joint, child, float(at))
    raise ConfigError(f"style '{style}' segment {segment}: expected a joint name or "
                      f"{{between: [Joint, Child], at: 0..1}}, got {value!r}", file=path)


def source_names(sources: dict[str, SegmentSource]) -> list[str]:
    """Every BVH joint name a style refers to, in first-use order."""
    names: list[str] = []
    for src in sources.values():
        for name in (src.joint, src.child):
            if name is not None and name not in names:
                names.append(name)
    return names


# -- the hierarchy --------------------------------------------------------------------

@dataclass
class BvhJoint:
    name: str
    parent: int                      # index into the joint list, -1 for the root
    line: int                        # where the joint is declared
    offset: np.ndarray | None = None
    channels: list[str] = field(default_factory=list)
    first_channel: int = 0           # column of its first channel in a motion row
    end_site: bool = False


@dataclass
class Hierarchy:
    joints: list[BvhJoint]
    n_channels: int

    def index(self, name: str) -> int:
        return next(i for i, j in enumerate(self.joints) if j.name == name)

    def rest_positions(self) -> np.ndarray:
        """World positions of every joint and end site with every channel zero (file units)."""
        pos = np.zeros((len(self.joints), 3))
        for i, joint in enumerate(self.joints):
            if joint.parent >= 0:
                pos[i] = pos[joint.parent] + joint.offset
        return pos


class _HierarchyParser:
    """HIERARCHY ... MOTION, one line at a time."""

    def __init__(self, path: Path):
        self.path = path
        self.joints: list[BvhJoint] = []
        self.stack: list[int] = []       # open braces: the joint each belongs to
        self.pending: int | None = None  # a declared joint whose '{' has not come yet
        self.n_channels = 0
        self.root_closed = False

    def fail(self, cause: str, line: int):
        raise InputError(cause, file=self.path, line=line)

    def feed(self, words: list[str], line: int) -> bool:
        """One non-blank header line after HIERARCHY; True when it was MOTION."""
        keyword = words[0]
        if keyword in ("{", "}") and len(words) > 1:
            self.fail(f"expected '{keyword}' alone on its line, got '{' '.join(words)[:40]}'", line)
        if keyword == "MOTION":
            self._finish(line)
            return True
        if self.root_closed:
            self.fail(f"'{' '.join(words)[:40]}' after the root joint's closing brace (expected MOTION)", line)
        if keyword in ("ROOT", "JOINT") or (keyword == "End" and [w.lower() for w in words[1:2]] == ["site"]):
            self._declare(keyword, words, line)
        elif keyword == "{":
            self._open(line)
        elif keyword == "}":
            self._close(line)
        elif keyword == "OFFSET":
            self._offset(words, line)
        elif keyword == "CHANNELS":
            self._channels(words, line)
        else:
            self.fail(f"unexpected '{keyword[:40]}' in the HIERARCHY", line)
        trailing = words[-1] if keyword in ("ROOT", "JOINT", "End") and len(words) > 1 else None
        if trailing == "{":  # 'JOINT Name {' on one line
            self._open(line)
        return False

    def _declare(self, keyword: str, words: list[str], line: int) -> None:
        if self.pending is not None:
            self.fail(f"'{keyword}' before the '{{' of {self.joints[self.pending].name}", line)
        name_words = words[1:] if keyword != "End" else ["End", "Site"]
        if name_words and name_words[-1] == "{" and keyword != "End":
            name_words = name_words[:-1]
        name = " ".join(name_words)
        if keyword == "ROOT":
            if self.joints:
                self.fail("a second ROOT (only one skeleton per file is supported)", line)
            parent = -1
        else:
            if not self.stack:
                self.fail(f"'{keyword}' outside any joint (expected ROOT first)", line)
            parent = self.stack[-1]
            if self.joints[parent].end_site:
                self.fail("an End Site cannot have children", line)
        if not name:
            self.fail(f"{keyword} without a name", line)
        if keyword != "End" and any(j.name == name and not j.end_site for j in self.joints):
            self.fail(f"joint name '{name}' used twice", line)
        parent_name = self.joints[parent].name if parent >= 0 else ""
        label = f"{parent_name} End Site" if keyword == "End" else name
        self.joints.append(BvhJoint(label, parent, line, end_site=keyword == "End"))
        self.pending = len(self.joints) - 1

    def _open(self, line: int) -> None:
        if self.pending is None:
            self.fail("'{' without a ROOT, JOINT or End Site before it", line)
        self.stack.append(self.pending)
        self.pending = None

    def _close(self, line: int) -> None:
        if not self.stack:
            self.fail("unbalanced braces: '}' without a matching '{'", line)
        joint = self.joints[self.stack.pop()]
        if joint.offset is None:
            self.fail(f"{joint.name} (line {joint.line}) has no OFFSET", line)
        if joint.parent < 0:
            self.root_closed = True

    def _current(self, what: str, line: int) -> BvhJoint:
        if self.pending is not None or not self.stack:
            self.fail(f"{what} outside a joint's braces", line)
        return self.joints[self.stack[-1]]

    def _offset(self, words: list[str], line: int) -> None:
        joint = self._current("OFFSET", line)
        if joint.offset is not None:
            self.fail(f"a second OFFSET for {joint.name}", line)
        joint.offset = _three_numbers(words[1:], "OFFSET", self.path, line)

    def _channels(self, words: list[str], line: int) -> None:
        joint = self._current("CHANNELS", line)
        if joint.end_site:
            self.fail("an End Site cannot have CHANNELS", line)
        if joint.channels:
            self.fail(f"a second CHANNELS line for {joint.name}", line)
        try:
            count = int(words[1])
        except (IndexError, ValueError):
            self.fail("CHANNELS must start with the channel count", line)
        names = words[2:]
        if count != len(names) or count < 0:
            self.fail(f"CHANNELS declares {count} channels but lists {len(names)}", line)
        canonical = {c.lower(): c for c in CHANNEL_NAMES}
        for name in names:
            if name.lower() not in canonical:
                self.fail(f"unknown channel '{name[:40]}' (expected X/Y/Z position or rotation)", line)
        channels = [canonical[n.lower()] for n in names]
        if len(set(channels)) != len(channels):
            self.fail(f"a channel listed twice for {joint.name}", line)
        joint.channels = channels
        joint.first_channel = self.n_channels
        self.n_channels += count

    def _finish(self, line: int) -> None:
        if not self.joints:
            self.fail("MOTION before any ROOT: the HIERARCHY is empty", line)
        if self.pending is not None or self.stack:
            open_joint = self.joints[self.pending if self.pending is not None else self.stack[-1]]
            self.fail(f"unbalanced braces: {open_joint.name} (line {open_joint.line}) is not closed before MOTION",
                      line)
        if self.n_channels == 0:
            self.fail("the HIERARCHY declares no CHANNELS", line)

    def hierarchy(self) -> Hierarchy:
        return Hierarchy(self.joints, self.n_channels)


def _three_numbers(words, what: str, path, line: int) -> np.ndarray:
    if len(words) != 3:
        raise InputError(f"{what} needs 3 numbers, got {len(words)}", file=path, line=line)
    try:
        values = np.array([float(w) for w in words])
    except ValueError:
        bad = next(w for w in words if not _is_float(w))
        raise InputError(f"non-numeric {what} value '{bad[:20]}'", file=path, line=line) from None
    if not np.all(np.isfinite(values)):
        raise InputError(f"non-finite {what} value", file=path, line=line)
    return values


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# -- forward kinematics -------------------------------------------------------------

def _elementary(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about one file axis."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    rows = {"X": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
            "Y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
            "Z": [[c, -s, zero], [s, c, zero], [zero, zero, one]]}[axis]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def forward_kinematics(hierarchy: Hierarchy, values: np.ndarray, needed=None) -> tuple[np.ndarray, np.ndarray]:
    """World positions (n, joints, 3) and rotations (n, joints, 3, 3) of every joint, file axes and units.

    ``values``: (n, channels) motion rows, rotations in degrees.  ``needed``:
    indices of the joints to compute (their ancestors included); the others stay zero.
    """
    n = len(values)
    pos = np.zeros((n, len(hierarchy.joints), 3))
    rot = np.zeros((n, len(hierarchy.joints), 3, 3))
    for i, joint in enumerate(hierarchy.joints):
        if needed is not None and i not in needed:
            continue
        translation = np.tile(joint.offset, (n, 1))
        local = np.broadcast_to(np.eye(3), (n, 3, 3))
        for k, channel in enumerate(joint.channels):
            column = values[:, joint.first_channel + k]
            if channel.endswith("position"):
                translation[:, AXES[channel[0].lower()]] = column
            else:
                local = local @ _elementary(channel[0], column)
        if joint.parent < 0:
            pos[:, i], rot[:, i] = translation, local
        else:
            parent_rot = rot[:, joint.parent]
            pos[:, i] = pos[:, joint.parent] + np.einsum("nij,nj->ni", parent_rot, translation)
            rot[:, i] = parent_rot @ local
    return pos, rot


# -- style, unit, axes ------------------------------------------------------------------

@dataclass
class SkeletonFit:
    style: str
    prefix: str                         # namespace in front of every name, often ""
    sources: dict[str, SegmentSource]   # Xsens segment -> where it comes from (names without the prefix)


def detect_style(hierarchy: Hierarchy, path) -> SkeletonFit:
    """The style whose joint names all occur in the file (the most specific one); else an InputError."""
    names = {j.name for j in hierarchy.joints if not j.end_site}
    root = hierarchy.joints[0].name
    fits, nearest = [], None
    for style, sources in skeleton_styles().items():
        pelvis = sources["Pelvis"].joint
        prefix = root[: -len(pelvis)] if root.endswith(pelvis) else ""
        wanted = source_names(sources)
        missing = [n for n in wanted if prefix + n not in names]
        if not missing:
            fits.append((len(wanted), style, prefix, sources))
        elif nearest is None or len(missing) < len(nearest[1]):
            nearest = (style, missing)
    if not fits:
        style, missing = nearest
        shown = ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else "")
        raise InputError(f"unknown BVH skeleton: no joint-name style of models/bvh_skeletons.yaml fits "
                         f"(nearest: {style}, which lacks {shown})", file=path)
    _, style, prefix, sources = max(fits, key=lambda f: f[0])
    fit = SkeletonFit(style, prefix, sources)
    _check_between(hierarchy, fit, path)
    return fit


def _check_between(hierarchy: Hierarchy, fit: SkeletonFit, path) -> None:
    """A point 'between' two joints rides on the first one's bone only if the second is its child."""
    for segment, src in fit.sources.items():
        if src.child is None:
            continue
        child = hierarchy.joints[hierarchy.index(fit.prefix + src.child)]
        if child.parent != hierarchy.index(fit.prefix + src.joint):
            raise InputError(f"skeleton style {fit.style}: {segment} lies between {src.joint} and {src.child}, "
                             f"but {src.child} is not a child of {src.joint} here", file=path, line=child.line)


def _snap_axis(direction: np.ndarray) -> np.ndarray | None:
    """The signed file axis a direction points along (within about 37°), or None."""
    norm = np.linalg.norm(direction)
    if norm == 0:
        return None
    k = int(np.argmax(np.abs(direction)))
    if abs(direction[k]) < 0.8 * norm:
        return None
    axis = np.zeros(3)
    axis[k] = np.sign(direction[k])
    return axis


def zup_rotation(hierarchy: Hierarchy, fit: SkeletonFit, up_axis: str, path) -> np.ndarray:
    """Rotation from file axes to the project's (x forward, y left, z up), from the rest pose."""
    rest = hierarchy.rest_positions()
    at = lambda seg: rest[hierarchy.index(fit.prefix + fit.sources[seg].joint)]  # noqa: E731
    if up_axis == "auto":
        up = _snap_axis(at("Head") - at("Pelvis"))
        if up is None:
            raise InputError("cannot tell the up axis: the rest pose's pelvis-to-head direction is not along a "
                             "file axis (set ingest.bvh_up_axis)", file=path)
    elif up_axis in AXES:
        up = np.eye(3)[AXES[up_axis]]
    else:
        raise ConfigError(f"ingest.bvh_up_axis must be auto, x, y or z, got {up_axis!r}")
    left = _snap_axis(at("LeftUpperLeg") - at("RightUpperLeg"))
    if left is None or abs(left @ up) > 0:
        raise InputError("cannot tell left from right: the rest pose's right-to-left hip direction is not along "
                         "a file axis across the up axis", file=path)
    forward = np.cross(left, up)
    return np.array([forward, left, up])


def length_scale(hierarchy: Hierarchy, up: np.ndarray, unit: str, path) -> tuple[str, float, float]:
    """(unit, metres per file unit, standing height in m) from the rest pose's extent along the up axis."""
    extent = np.ptp(hierarchy.rest_positions() @ up)
    if unit != "auto":
        if unit not in LENGTH_UNITS:
            raise ConfigError(f"ingest.bvh_length_unit must be auto or one of {', '.join(LENGTH_UNITS)}, got {unit!r}")
        return unit, LENGTH_UNITS[unit], extent * LENGTH_UNITS[unit]
    if extent <= 0:
        raise InputError("cannot tell the length unit: the rest pose has no height (all OFFSETs along the up "
                         "axis are zero; set ingest.bvh_length_unit)", file=path)
    best = min(LENGTH_UNITS, key=lambda u: abs(math.log(extent * LENGTH_UNITS[u] / TYPICAL_HEIGHT_M)))
    height = extent * LENGTH_UNITS[best]
    low, high = PLAUSIBLE_HEIGHT_M
    if not low <= height <= high:
        raise InputError(f"cannot tell the length unit: the skeleton is {extent:g} file units tall, not a human "
                         f"height in {', '.join(LENGTH_UNITS)} (set ingest.bvh_length_unit)", file=path)
    return best, LENGTH_UNITS[best], height


def frame_rate_from(frame_time: float) -> float:
    """1 / Frame Time, snapped to a whole number of Hz when the file's rounding explains the difference.

    Exporters print Frame Time with about six decimals (0.008333 for 120 Hz);
    a rate within 0.05 % of an integer is taken to be that integer.
    """
    rate = 1.0 / frame_time
    whole = round(rate)
    if whole > 0 and abs(rate - whole) <= 5e-4 * rate:
        return float(whole)
    return float(f"{rate:.6g}")


# -- the recording ----------------------------------------------------------------------

@dataclass
class BvhRecording(SegmentRecording):
    """A BVH take as Xsens segments, with the attributes the ingest stage reads from an MvnxRecording.

    Positions in m in the project's Z-up axes (``streams['position']``, (n, 23 * 3)),
    orientations as quaternions w,x,y,z (``streams['orientation']``, (n, 23 * 4)).
    A BVH file has no MVN joint angles, points, contacts or centre of mass.
    """

    path: Path
    frame_rate: float
    frame_time_s: float                 # as the file states it
    skeleton_style: str
    joint_prefix: str
    segment_joints: dict[str, str]      # Xsens segment -> the BVH joint it comes from (or 'A..B@f')
    bvh_joints: list[str]
    length_unit: str
    length_scale: float                 # m per file unit
    standing_height_m: float
    zup_rotation: np.ndarray            # file axes -> x forward, y left, z up
    rest_pose_deviation_deg: dict       # per T-pose bone, its angle from Xsens's identity pose at the BVH rest pose
    frame_index: np.ndarray             # (n,) 0, 1, ...: the motion row
    frame_line: np.ndarray              # (n,) the file line of each row
    streams: dict[str, np.ndarray]
    segments: list[str] = field(default_factory=lambda: list(XSENS_SEGMENTS))
    segment_points: dict = field(default_factory=dict)
    joints: list[str] = field(default_factory=list)
    foot_contacts: list[str] = field(default_factory=list)

    def describe(self) -> dict:
        """What was decided about the file, for metadata and summaries."""
        return {"format": "bvh", "skeleton_style": self.skeleton_style, "length_unit": self.length_unit,
                "standing_height_m": round(self.standing_height_m, 4),
                "zup_rotation": self.zup_rotation.astype(int).tolist(), "frame_time_s": self.frame_time_s,
                "rest_pose_deviation_deg": self.rest_pose_deviation_deg,
                "segment_joints": self.segment_joints}


class _SegmentPoser:
    """Motion rows (file units, degrees) -> the 23 Xsens segment poses (m, Z-up, quaternions w,x,y,z)."""

    def __init__(self, hierarchy: Hierarchy, fit: SkeletonFit, A: np.ndarray, scale: float):
        self.hierarchy, self.A, self.scale = hierarchy, A, scale
        self.sources = [(hierarchy.index(fit.prefix + s.joint),
                         None if s.child is None else hierarchy.index(fit.prefix + s.child), s.at)
                        for s in (fit.sources[seg] for seg in XSENS_SEGMENTS)]
        self.needed = self._with_ancestors({i for src in self.sources for i in src[:2] if i is not None})

    def _with_ancestors(self, joints: set[int]) -> set[int]:
        """Fingers, toes' tips and End Sites need no forward kinematics: only the mapped joints' chains."""
        needed = set()
        for i in joints:
            while i >= 0 and i not in needed:
                needed.add(i)
                i = self.hierarchy.joints[i].parent
        return needed

    def __call__(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = forward_kinematics(self.hierarchy, rows, self.needed)
        n = len(rows)
        seg_pos = np.empty((n, len(self.sources), 3))
        seg_rot = np.empty((n, len(self.sources), 3, 3))
        for k, (joint, child, at) in enumerate(self.sources):
            seg_pos[:, k] = pos[:, joint] if child is None else (1 - at) * pos[:, joint] + at * pos[:, child]
            seg_rot[:, k] = rot[:, joint]
        seg_pos = seg_pos @ self.A.T * self.scale
        seg_rot = self.A @ seg_rot @ self.A.T
        quat = Rotation.from_matrix(seg_rot.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
        quat[quat[:, 0] < 0] *= -1  # one hemisphere, w >= 0, as the rest of ingest writes them
        return seg_pos.reshape(n, -1), quat.reshape(n, -1)


class _Reader:
    def __init__(self, path: Path, length_unit: str, up_axis: str):
        self.path, self.length_unit, self.up_axis = path, length_unit, up_axis
        self.line = 0

    def fail(self, cause: str, *, line: int | None = None, frame: int | None = None):
        raise InputError(cause, file=self.path, line=self.line if line is None else line, frame=frame)

    def read(self) -> BvhRecording:
        try:
            with open(self.path, "rb") as fh, warnings.catch_warnings():
                warnings.simplefilter("error", DeprecationWarning)  # np.fromstring stopping at a bad token
                lines = self._lines(fh)
                hierarchy = self._hierarchy(lines)
                fit = detect_style(hierarchy, self.path)
                A = zup_rotation(hierarchy, fit, self.up_axis, self.path)
                unit, scale, height = length_scale(hierarchy, A[2], self.length_unit, self.path)
                n_declared, frame_time = self._motion_header(lines)
                pose = _SegmentPoser(hierarchy, fit, A, scale)
                positions, orientations, row_lines = self._rows(lines, hierarchy.n_channels, n_declared, pose)
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror or exc}", file=self.path) from None
        return BvhRecording(
            path=self.path, frame_rate=frame_rate_from(frame_time), frame_time_s=frame_time,
            skeleton_style=fit.style, joint_prefix=fit.prefix,
            segment_joints={seg: _describe_source(fit.sources[seg]) for seg in XSENS_SEGMENTS},
            bvh_joints=[j.name for j in hierarchy.joints if not j.end_site], length_unit=unit,
            length_scale=scale, standing_height_m=height, zup_rotation=A,
            rest_pose_deviation_deg=rest_pose_deviation(pose, hierarchy.n_channels),
            frame_index=np.arange(len(row_lines), dtype=np.int64), frame_line=np.asarray(row_lines, dtype=np.int64),
            streams={"position": positions, "orientation": orientations})

    def _lines(self, fh):
        """The text of every line, counted in self.line; undecodable bytes are an error naming the line."""
        for raw in fh:
            self.line += 1
            try:
                yield raw.decode("utf-8-sig" if self.line == 1 else "utf-8")
            except UnicodeDecodeError:
                self.fail("not a text file (undecodable bytes; not a BVH file)")

    def _next_words(self, lines, expecting: str) -> list[str]:
        for text in lines:
            words = text.split()
            if words:
                return words
        if self.line == 0:
            self.fail("empty file (no HIERARCHY)", line=1)
        self.fail(f"the file ends where {expecting} was expected")

    def _hierarchy(self, lines) -> Hierarchy:
        words = self._next_words(lines, "HIERARCHY")
        if words[0] != "HIERARCHY":
            self.fail(f"the file starts with '{' '.join(words)[:40]}', expected HIERARCHY (not a BVH file)")
        parser = _HierarchyParser(self.path)
        while not parser.feed(self._next_words(lines, "the rest of the HIERARCHY and MOTION"), self.line):
            pass
        return parser.hierarchy()

    def _motion_header(self, lines) -> tuple[int, float]:
        frames_text = self._labelled(lines, "Frames:")
        try:
            n_frames = int(frames_text)
        except ValueError:
            self.fail(f"'Frames:' must be a whole number, got '{frames_text[:20]}'")
        if n_frames < 0:
            self.fail(f"'Frames:' must not be negative, got {n_frames}")
        time_text = self._labelled(lines, "Frame Time:")
        try:
            frame_time = float(time_text)
        except ValueError:
            self.fail(f"'Frame Time:' must be a number, got '{time_text[:20]}'")
        if not (math.isfinite(frame_time) and frame_time > 0):
            self.fail(f"'Frame Time:' must be positive, got {time_text}")
        return n_frames, frame_time

    def _labelled(self, lines, label: str) -> str:
        words = self._next_words(lines, f"'{label}'")
        text = " ".join(words)
        if not text.lower().startswith(label.lower()):  # some exporters write 'Frame time:'
            self.fail(f"expected '{label}' after MOTION, got '{text[:40]}'")
        value = text[len(label):].split()
        if len(value) != 1:
            self.fail(f"'{label}' needs one value, got {len(value)}")
        return value[0]

    def _rows(self, lines, width: int, n_declared: int, pose) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """Every motion row, posed block by block; exactly ``n_declared`` rows or an error."""
        positions, orientations, row_lines = [], [], []
        block = np.empty((min(_BLOCK_FRAMES, max(n_declared, 1)), width))
        fill = 0
        for text in lines:
            if not text.strip():
                continue
            frame = len(row_lines)
            if frame >= n_declared:
                self.fail(f"more motion rows than 'Frames: {n_declared}' declares", frame=frame)
            block[fill] = self._row(text, width, frame)
            row_lines.append(self.line)
            fill += 1
            if fill == len(block):
                self._pose_block(block, fill, pose, positions, orientations)
                fill = 0
        if len(row_lines) < n_declared:
            self.fail(f"'Frames: {n_declared}' but the file ends after {len(row_lines)} motion rows",
                      frame=len(row_lines))
        if fill:
            self._pose_block(block, fill, pose, positions, orientations)
        n_seg = len(XSENS_SEGMENTS)
        return (np.concatenate(positions) if positions else np.empty((0, 3 * n_seg)),
                np.concatenate(orientations) if orientations else np.empty((0, 4 * n_seg)), row_lines)

    @staticmethod
    def _pose_block(block, fill, pose, positions, orientations) -> None:
        pos, quat = pose(block[:fill])
        positions.append(pos)
        orientations.append(quat)

    def _row(self, text: str, width: int, frame: int) -> np.ndarray:
        try:  # the fast path: numpy parses the whole row in C
            values = np.fromstring(text, sep=" ")
        except (ValueError, DeprecationWarning):  # numpy < 2.3 warns (an error inside read())
            values = None
        if values is not None and values.size == width and np.all(np.isfinite(values)):
            return values
        words = text.split()  # the slow path, only to say what is wrong
        if len(words) != width:
            self.fail(f"wrong number of values in a motion row: {len(words)}, the HIERARCHY has {width} channels",
                      frame=frame)
        try:
            values = np.array(words, dtype=float)
        except ValueError:
            bad = next(k for k, w in enumerate(words) if not _is_float(w))
            self.fail(f"non-numeric value '{words[bad][:20]}' (value {bad + 1})", frame=frame)
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            self.fail(f"non-finite value '{words[bad]}' (value {bad + 1})", frame=frame)
        return values


def rest_pose_deviation(pose: _SegmentPoser, n_channels: int) -> dict[str, float]:
    """Angle (deg) of each limb bone at the BVH rest pose from its direction in Xsens's identity pose.

    Segment orientations take the rest pose to be the identity pose; a rest pose
    that is not a T-pose (an A-pose, arms down) leaves that deviation in every
    orientation of the bone, and these numbers say how large it is.
    """
    rest, _ = pose(np.zeros((1, n_channels)))
    rest = rest.reshape(len(XSENS_SEGMENTS), 3)
    out = {}
    for (a, b), direction in T_POSE_BONES.items():
        bone = rest[XSENS_SEGMENTS.index(b)] - rest[XSENS_SEGMENTS.index(a)]
        norm = np.linalg.norm(bone)
        angle = np.degrees(np.arccos(np.clip(bone @ np.asarray(direction) / norm, -1, 1))) if norm else 180.0
        out[f"{a}-{b}"] = round(float(angle), 2)
    return out


def _describe_source(src: SegmentSource) -> str:
    return src.joint if src.child is None else f"{src.joint}..{src.child}@{src.at:g}"


def read_bvh(path, *, length_unit: str = "auto", up_axis: str = "auto") -> BvhRecording:
    """Read a BVH file as the 23 Xsens segments.  ``length_unit``: auto, m, cm, mm, inch; ``up_axis``: auto, x, y, z."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    return _Reader(path, str(length_unit), str(up_axis).lower()).read()
