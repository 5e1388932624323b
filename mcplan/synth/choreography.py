"""The climb, written down: contact sequence, keyframe targets and the phase timeline.

C0 {LFoot, RFoot} -> +LHand -> +RHand -> +LElbow -> +RElbow -> -LFoot -> +LKnee
-> -RFoot -> +RKnee (stages C0..C8).  Contact targets are given for a 1.75 m
person and scaled by body height (x, y) and table height (z); the IK then
finds the posture.  Keyframe ``k`` is the posture held in stage ``k``; the
stages that begin with a release (C5, C7) start from a weight-shift posture
(``K4_shift``, ``K6_shift``) and their keyframe is the next touchdown's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

LINKS = ("LFoot", "RFoot", "LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee")

# (stage, added link, removed link)
SEQUENCE = [
    (0, None, None), (1, "LHand", None), (2, "RHand", None), (3, "LElbow", None), (4, "RElbow", None),
    (5, None, "LFoot"), (6, "LKnee", None), (7, None, "RFoot"), (8, "RKnee", None),
]


def stage_contacts() -> list[list[str]]:
    """The contact set of every stage, links in the canonical order."""
    current = {"LFoot", "RFoot"}
    out = []
    for _, added, removed in SEQUENCE:
        if added:
            current.add(added)
        if removed:
            current.discard(removed)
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


def keyframes(body_height: float, table_size) -> dict:
    """Keyframe targets for a demonstrator of this height climbing onto this table."""
    s = body_height / 1.75
    H = body_height
    h = float(table_size[2])
    xf = -0.29 * s                 # heel centres: the toes end ~4 cm from the near face
    feet = {"LFoot": ("floor", np.array([xf, 0.10 * s, 0.0])),
            "RFoot": ("floor", np.array([xf, -0.10 * s, 0.0]))}
    # on a shallow table everything moves back to keep the hands 0.1 m from the far edge
    # (the forearm, palm to elbow, stays 0.30 s long; the knees stay 0.1 m behind the elbows)
    x_hand, x_elbow, x_knee = 0.60 * s, 0.30 * s, 0.15 * s
    if x_hand > table_size[0] - 0.10:
        x_hand = table_size[0] - 0.10
        x_elbow = x_hand - 0.30 * s
        x_knee = min(x_knee, x_elbow - 0.10)
    hands = {"LHand": ("obstacle_top", np.array([x_hand, 0.22 * s, h])),
             "RHand": ("obstacle_top", np.array([x_hand, -0.22 * s, h]))}
    elbows = {"LElbow": ("obstacle_top", np.array([x_elbow, 0.24 * s, h])),
              "RElbow": ("obstacle_top", np.array([x_elbow, -0.24 * s, h]))}
    knees = {"LKnee": ("obstacle_top", np.array([x_knee, 0.10 * s, h])),
             "RKnee": ("obstacle_top", np.array([x_knee, -0.10 * s, h]))}
    hand_flat = {"LeftHand": (_yaw(-90), 0.3), "RightHand": (_yaw(90), 0.3)}
    forearm_flat = {}
    shin_back = {"LeftLowerLeg": (_pitch(90), 0.05), "RightLowerLeg": (_pitch(90), 0.05)}
    hip_kneel = min(0.51 * H, h + 0.28 * s)

    def pick(d, *names):
        return {n: d[n] for n in names if n in d}

    k = {}
    k["K0"] = Keyframe("K0", dict(feet), np.array([-0.23 * s, 0.0, 0.528 * H]))
    k["K1"] = Keyframe("K1", {**feet, **pick(hands, "LHand")}, np.array([-0.18 * s, 0.0, 0.50 * H]),
                       25.0, 70.0, segment_rotations=pick(hand_flat, "LeftHand"))
    k["K2"] = Keyframe("K2", {**feet, **hands}, np.array([-0.22 * s, 0.0, 0.50 * H]),
                       25.0, 60.0, segment_rotations=dict(hand_flat))
    k["K3"] = Keyframe("K3", {**feet, **hands, **pick(elbows, "LElbow")},
                       np.array([-0.20 * s, 0.0, 0.50 * H]), 35.0, 75.0,
                       segment_rotations={**hand_flat, **pick(forearm_flat, "LeftForeArm")})
    k["K4"] = Keyframe("K4", {**feet, **hands, **elbows}, np.array([-0.20 * s, 0.0, 0.50 * H]),
                       35.0, 80.0, segment_rotations={**hand_flat, **forearm_flat})
    k["K4_shift"] = Keyframe("K4_shift", {**feet, **hands, **elbows},
                             np.array([-0.18 * s, -0.05 * s, 0.50 * H]), 35.0, 80.0,
                             segment_rotations={**hand_flat, **forearm_flat})
    k["K6"] = Keyframe("K6", {**pick(feet, "RFoot"), **hands, **elbows, **pick(knees, "LKnee")},
                       np.array([-0.15 * s, -0.02 * s, hip_kneel]), 45.0, 80.0,
                       segment_rotations={**hand_flat, **forearm_flat, **pick(shin_back, "LeftLowerLeg")})
    k["K6_shift"] = Keyframe("K6_shift", {**pick(feet, "RFoot"), **hands, **elbows, **pick(knees, "LKnee")},
                             np.array([-0.13 * s, 0.02 * s, hip_kneel + 0.02 * s]), 45.0, 80.0,
                             segment_rotations={**hand_flat, **forearm_flat, **pick(shin_back, "LeftLowerLeg")})
    k["K8"] = Keyframe("K8", {**hands, **elbows, **knees}, np.array([-0.13 * s, 0.0, h + 0.30 * s]),
                       55.0, 80.0, segment_rotations={**hand_flat, **forearm_flat, **shin_back})
    return k


# The phases of the climb, in order: (kind, from keyframe, to keyframe, moving link, nominal seconds).
# "hold": stay still; "reach": move so that the link touches down at the phase end;
# "shift": move the body with contacts fixed; "swing": release a link at the phase
# start and touch down with another at its end.
PHASES = [
    ("hold", "K0", "K0", None, "lead_in"),
    ("reach", "K0", "K1", "LHand", "reach"),
    ("hold", "K1", "K1", None, "hold"),
    ("reach", "K1", "K2", "RHand", "reach"),
    ("hold", "K2", "K2", None, "hold"),
    ("reach", "K2", "K3", "LElbow", "reach"),
    ("hold", "K3", "K3", None, "hold"),
    ("reach", "K3", "K4", "RElbow", "reach"),
    ("hold", "K4", "K4", None, "hold"),
    ("shift", "K4", "K4_shift", None, "shift"),
    ("swing", "K4_shift", "K6", ("LFoot", "LKnee"), "swing"),
    ("hold", "K6", "K6", None, "hold"),
    ("shift", "K6", "K6_shift", None, "shift"),
    ("swing", "K6_shift", "K8", ("RFoot", "RKnee"), "swing"),
    ("hold", "K8", "K8", None, "tail"),
]


@dataclass
class Phase:
    kind: str
    start_key: str
    end_key: str
    t0: float
    t1: float
    released: str | None
    added: str | None


def nominal_duration(phase_seconds: dict) -> float:
    """Length of the climb at the nominal phase lengths (s)."""
    return sum(phase_seconds[name] for *_, name in PHASES)


def timeline(phase_seconds: dict, duration: float | None) -> list[Phase]:
    """Phase start/end times; ``duration`` (s) rescales the nominal phase lengths."""
    nominal = [phase_seconds[name] for *_, name in PHASES]
    scale = 1.0 if duration is None else duration / sum(nominal)
    t = 0.0
    out = []
    for (kind, a, b, link, _), length in zip(PHASES, nominal):
        released, added = (link if kind == "swing" else (None, link if kind == "reach" else None))
        out.append(Phase(kind, a, b, t, t + length * scale, released, added))
        t += length * scale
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
