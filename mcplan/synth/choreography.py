"""The climb, written down: contact sequence, keyframe targets and the phase timeline of a style.

The default style (``classic``, mcplan/synth/styles.py): C0 {LFoot, RFoot} ->
+LHand -> +RHand -> +LElbow -> +RElbow -> -LFoot -> +LKnee -> -RFoot -> +RKnee
(stages C0..C8).  Contact targets are given for a 1.75 m
person and scaled by body height (x, y) and table height (z); the IK then
finds the posture.  Keyframe ``k`` is the posture held in stage ``k``; the
stages that begin with a release (C5, C7) start from a weight-shift posture
(``K4_shift``, ``K6_shift``) and their keyframe is the next touchdown's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from mcplan.synth.styles import DEFAULT_STYLE, STYLES, Pose, Style

LINKS = ("LFoot", "RFoot", "LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee")

def stage_contacts(style: Style = STYLES[DEFAULT_STYLE]) -> list[list[str]]:
    """The contact set of every stage, links in the canonical order."""
    current = {"LFoot", "RFoot"}
    out = [[l for l in LINKS if l in current]]
    for move in style.moves:
        if move.released:
            current.discard(move.released)
            out.append([l for l in LINKS if l in current])
        current.add(move.added)
        out.append([l for l in LINKS if l in current])
    return out


def _yaw(deg):
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def _pitch(deg):
    return Rotation.from_euler("y", deg, degrees=True).as_matrix()


@dataclass
class Keyframe:
    name: str
    contacts: dict                         # link -> (surface, target point in the obstacle frame)
    pelvis: np.ndarray                     # soft pelvis (hip origin) position target
    pelvis_pitch_deg: float = 0.0          # soft pelvis orientation (forward tilt)
    chest_pitch_deg: float = 0.0           # soft T8 orientation (forward tilt)
    free_points: dict = field(default_factory=dict)     # link -> soft target for a link in the air
    segment_rotations: dict = field(default_factory=dict)   # segment -> (rotation, weight)


REAL_SHIN_SLOPE_DEG = 19.0   # real skeleton: a kneeling shin slopes down to the ankle this much (deg) ...
REAL_SHIN_WEIGHT = 5.0       # ... and keeps that pitch while its knee rests (1/rad^2): a shin lying on the
                             # table does not pivot about the point it rests on, 13 cm off its bone


def contact_targets(body_height: float, table_size, real_knees: bool = False) -> dict:
    """link -> (surface, target point in the obstacle frame) for a person of this height on this table.

    ``real_knees`` is accepted for symmetry with keyframes (the targets are the same).
    """
    s = body_height / 1.75
    h = float(table_size[2])
    xf = -0.29 * s                 # heel centres: the toes end ~4 cm from the near face
    # on a shallow table everything moves back to keep the hands 0.1 m from the far edge
    # (the forearm, palm to elbow, stays 0.30 s long; the knees stay 0.1 m behind the elbows)
    x_hand, x_elbow, x_knee = 0.60 * s, 0.30 * s, 0.15 * s
    if x_hand > table_size[0] - 0.10:
        x_hand = table_size[0] - 0.10
        x_elbow = x_hand - 0.30 * s
        x_knee = min(x_knee, x_elbow - 0.10)
    return {"LFoot": ("floor", np.array([xf, 0.10 * s, 0.0])),
            "RFoot": ("floor", np.array([xf, -0.10 * s, 0.0])),
            "LHand": ("obstacle_top", np.array([x_hand, 0.22 * s, h])),
            "RHand": ("obstacle_top", np.array([x_hand, -0.22 * s, h])),
            "LElbow": ("obstacle_top", np.array([x_elbow, 0.24 * s, h])),
            "RElbow": ("obstacle_top", np.array([x_elbow, -0.24 * s, h])),
            "LKnee": ("obstacle_top", np.array([x_knee, 0.10 * s, h])),
            "RKnee": ("obstacle_top", np.array([x_knee, -0.10 * s, h]))}


# segment orientations kept while a link rests (yaw free): palms flat, shins level
RESTING_ROTATIONS = {"LHand": ("LeftHand", lambda: _yaw(-90), 0.3), "RHand": ("RightHand", lambda: _yaw(90), 0.3),
                     "LKnee": ("LeftLowerLeg", lambda: _pitch(90), 0.05),
                     "RKnee": ("RightLowerLeg", lambda: _pitch(90), 0.05)}


def _pelvis_target(pose: Pose, body_height: float, table_height: float) -> np.ndarray:
    s = body_height / 1.75
    kind, value = pose.height
    if kind == "stand":
        z = value * body_height
    elif kind == "kneel":
        hip_kneel = min(0.51 * body_height, table_height + 0.28 * s)
        z = hip_kneel + value * s if value else hip_kneel
    else:
        z = table_height + value * s
    return np.array([pose.x * s, pose.y * s, z])


FIST_ROLL_DEG = 30.0   # a resting fist tips forward onto its knuckles this far after every other move
FIST_ROLL_WEIGHT = 5.0  # IK weight of the rolled fist's orientation (1/rad^2): it must win over the posture


def _resting_rotation(link: str, fist_roll_deg: float, real_knees: bool = False) -> tuple:
    segment, rotation, weight = RESTING_ROTATIONS[link]
    if fist_roll_deg and link.endswith("Hand"):   # the wrist rises, the knuckles stay
        return segment, (_pitch(fist_roll_deg) @ rotation(), FIST_ROLL_WEIGHT)
    if real_knees and link.endswith("Knee"):      # the shin keeps its slope while the knee rests
        return segment, (_pitch(90.0 - REAL_SHIN_SLOPE_DEG), REAL_SHIN_WEIGHT)
    return segment, (rotation(), weight)


def _keyframe(name: str, links: list, pose: Pose, targets: dict, body_height: float, table_height: float,
              fist_roll_deg: float = 0.0, real_knees: bool = False):
    rotations = dict(_resting_rotation(l, fist_roll_deg, real_knees) for l in LINKS
                     if l in links and l in RESTING_ROTATIONS)
    return Keyframe(name, {l: targets[l] for l in LINKS if l in links},
                    _pelvis_target(pose, body_height, table_height), pose.pelvis_pitch, pose.chest_pitch,
                    segment_rotations=rotations)


def _knee_ready(move, targets: dict, body_height: float) -> np.ndarray:
    s = body_height / 1.75
    x, z = move.knee_ready
    return np.array([x * s, targets[move.added][1][1], z * s])


def keyframes(body_height: float, table_size, style: Style = STYLES[DEFAULT_STYLE],
              rolling_fists: bool = False, real_knees: bool = False) -> dict:
    """Keyframe targets for a demonstrator of this height climbing onto this table in this style.

    ``rolling_fists``: resting fists roll forward onto the knuckles in every other stage.
    ``real_knees``: resting shins keep the real skeleton's kneeling slope (REAL_SHIN_SLOPE_DEG).
    """
    targets = contact_targets(body_height, table_size, real_knees)
    h = float(table_size[2])
    contacts = stage_contacts(style)

    def roll(move_index):   # rolled after the 3rd, 5th, ... move unless it placed a hand
        move = style.moves[move_index]
        rolled = rolling_fists and move_index % 2 == 0 and move_index > 0 and not move.added.endswith("Hand")
        return FIST_ROLL_DEG if rolled else 0.0
    k = {"K0": _keyframe("K0", contacts[0], style.start, targets, body_height, h, real_knees=real_knees)}
    stage = 0
    for i, move in enumerate(style.moves):
        if move.released:
            name = f"K{stage}_shift"
            k[name] = _keyframe(name, contacts[stage], move.shift, targets, body_height, h, roll(i - 1), real_knees)
            if move.knee_ready:
                k[name].free_points[move.added] = _knee_ready(move, targets, body_height)
            stage += 1
        stage += 1
        k[f"K{stage}"] = _keyframe(f"K{stage}", contacts[stage], move.pose, targets, body_height, h, roll(i),
                                   real_knees)
    return k


def key_order(style: Style = STYLES[DEFAULT_STYLE]) -> list[str]:
    """The keyframes in the order they are reached (each is solved from the one before)."""
    return list(keyframes(1.75, (0.8, 3.8, 0.65), style))


def phases(style: Style = STYLES[DEFAULT_STYLE]) -> list[tuple]:
    """The phases of the climb, in order: (kind, from keyframe, to keyframe, moving link, length).

    "hold": stay still; "reach": move so that the link touches down at the phase end;
    "shift": move the body with contacts fixed; "swing": release a link at the phase
    start and touch down with another at its end.  A length is the name of a nominal
    phase length (synth.phase_s) or a number of seconds.
    """
    out = [("hold", "K0", "K0", None, "lead_in")]
    stage = 0
    for move in style.moves:
        here = f"K{stage}"
        if move.kind == "reach":
            stage += 1
            out.append(("reach", here, f"K{stage}", move.added, "reach"))
        else:
            shift = f"{here}_shift"
            stage += 2
            out.append(("shift", here, shift, None, "shift"))
            out.append(("swing", shift, f"K{stage}", (move.released, move.added), move.swing_s or "swing"))
        out.append(("hold", f"K{stage}", f"K{stage}", None, "hold"))
    out[-1] = out[-1][:4] + ("tail",)
    return out


PHASES = phases()


@dataclass
class Phase:
    kind: str
    start_key: str
    end_key: str
    t0: float
    t1: float
    released: str | None
    added: str | None
    hurry: float = 1.0        # how much faster than at its nominal length a fixed-length phase moves


def _length(phase_seconds: dict, length) -> float:
    return phase_seconds[length] if isinstance(length, str) else float(length)


def nominal_duration(phase_seconds: dict, style: Style = STYLES[DEFAULT_STYLE]) -> float:
    """Length of the climb at the nominal phase lengths (s)."""
    return sum(_length(phase_seconds, length) for *_, length in phases(style))


def timeline(phase_seconds: dict, duration: float | None, style: Style = STYLES[DEFAULT_STYLE]) -> list[Phase]:
    """Phase start/end times; ``duration`` (s) rescales the named phase lengths (numbers stay)."""
    plan = phases(style)
    nominal = [_length(phase_seconds, length) for *_, length in plan]
    fixed = sum(length for (*_, name), length in zip(plan, nominal) if not isinstance(name, str))
    scale = 1.0 if duration is None else (duration - fixed) / (sum(nominal) - fixed)
    t = 0.0
    out = []
    for (kind, a, b, link, name), nominal_length in zip(plan, nominal):
        length = nominal_length if not isinstance(name, str) else nominal_length * scale
        released, added = (link if kind == "swing" else (None, link if kind == "reach" else None))
        hurry = 1.0 if isinstance(name, str) else max(1.0, phase_seconds[kind] / length)
        out.append(Phase(kind, a, b, t, t + length, released, added, hurry))
        t += length
    return out


def stage_times(phases: list[Phase]) -> list[tuple[float, float]]:
    """(t_start, t_end) of the stages C0..C8: a stage begins at a touchdown or a release."""
    starts = [0.0]
    for ph in phases:
        if ph.kind == "reach":
            starts.append(ph.t1)
        elif ph.kind == "swing":
            starts.append(ph.t0)   # the release
            starts.append(ph.t1)   # the touchdown
    end = phases[-1].t1
    return [(a, b) for a, b in zip(starts, starts[1:] + [end])]
