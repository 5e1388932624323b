"""Climbing styles: each one a contact sequence with the posture of every stage, as data.

A style is a list of moves after the start posture.  A *reach* puts one more
link on the table; a *swing* releases a foot (after a weight-shift posture)
and later lands a knee.  Keyframe ``K<k>`` is the posture held in stage ``k``;
the weight-shift posture before the release that starts stage ``k`` is
``K<k-1>_shift``.  Postures are soft targets for a 1.75 m person: pelvis x, y
(scaled by body height), the pelvis height (standing: a fraction of body
height; kneeling and on the top: above the table) and forward tilts of the
pelvis and the chest.  Choreography turns a style into keyframes and phases.
"""

from __future__ import annotations

from dataclasses import dataclass

from mcplan.errors import ConfigError


@dataclass(frozen=True)
class Pose:
    x: float                 # pelvis x, m for a 1.75 m person (scaled by body height)
    y: float                 # pelvis y, likewise
    height: tuple            # ("stand", fraction of H) | ("kneel", extra m) | ("top", m above the table)
    pelvis_pitch: float      # forward tilt of the pelvis (deg)
    chest_pitch: float       # forward tilt of T8 (deg)


@dataclass(frozen=True)
class Move:
    kind: str                # "reach" or "swing"
    added: str               # the link that touches down at the end of the move
    pose: Pose               # the posture held once it has landed
    released: str | None = None   # swing: the foot released at the start of the swing
    shift: Pose | None = None     # swing: the weight-shift posture before the release
    swing_s: float | None = None  # swing: length from release to touchdown (s), None = synth.phase_s.swing
    knee_ready: tuple | None = None  # swing: (x, z) of the knee, m for a 1.75 m person, in the shift posture


@dataclass(frozen=True)
class Style:
    name: str
    summary: str             # what the style tests
    start: Pose
    moves: tuple
    hands: str = "palm"      # "palm" (flat hand) or "fist" (resting on the knuckles)


STAND = Pose(-0.23, 0.0, ("stand", 0.528), 0.0, 0.0)
LEAN_START = Pose(-0.21, 0.0, ("stand", 0.515), 30.0, 30.0)

_LEFT_HAND = Move("reach", "LHand", Pose(-0.18, 0.0, ("stand", 0.50), 25.0, 70.0))
_RIGHT_HAND = Move("reach", "RHand", Pose(-0.22, 0.0, ("stand", 0.50), 25.0, 60.0))
_LEFT_ELBOW = Move("reach", "LElbow", Pose(-0.20, 0.0, ("stand", 0.50), 35.0, 75.0))
_RIGHT_ELBOW = Move("reach", "RElbow", Pose(-0.20, 0.0, ("stand", 0.50), 35.0, 80.0))
_SHIFT_RIGHT = Pose(-0.18, -0.05, ("stand", 0.50), 35.0, 80.0)
_LEFT_KNEE = Move("swing", "LKnee", Pose(-0.15, -0.02, ("kneel", 0.0), 45.0, 80.0),
                  released="LFoot", shift=_SHIFT_RIGHT)
_SHIFT_LEFT = Pose(-0.13, 0.02, ("kneel", 0.02), 45.0, 80.0)
_RIGHT_KNEE = Move("swing", "RKnee", Pose(-0.13, 0.0, ("top", 0.30), 55.0, 80.0),
                   released="RFoot", shift=_SHIFT_LEFT)


def _late_release(move: Move, swing_s: float) -> Move:
    """The knee comes forward and up while its foot still stands, then the foot leaves ``swing_s`` before
    the knee lands."""
    return Move(move.kind, move.added, move.pose, move.released, move.shift, swing_s, knee_ready=(-0.02, 0.46))


STYLES = {s.name: s for s in (
    Style("classic", "hands, then forearms onto the top, then one knee after the other (the committed samples)",
          STAND, (_LEFT_HAND, _RIGHT_HAND, _LEFT_ELBOW, _RIGHT_ELBOW, _LEFT_KNEE, _RIGHT_KNEE)),
    Style("knees-first", "both knees on the top before the forearms: a different order of the same links",
          STAND, (_LEFT_HAND, _RIGHT_HAND,
                  Move("swing", "LKnee", Pose(-0.13, -0.02, ("kneel", 0.0), 50.0, 60.0),
                       released="LFoot", shift=Pose(-0.20, -0.05, ("stand", 0.50), 30.0, 60.0)),
                  Move("swing", "RKnee", Pose(-0.10, 0.0, ("top", 0.30), 50.0, 60.0),
                       released="RFoot", shift=Pose(-0.11, 0.02, ("kneel", 0.02), 50.0, 60.0)),
                  Move("reach", "LElbow", Pose(-0.10, 0.0, ("top", 0.30), 55.0, 75.0)),
                  Move("reach", "RElbow", Pose(-0.10, 0.0, ("top", 0.30), 55.0, 80.0)))),
    Style("fists-and-knees", "no forearms; the hands rest as fists on their knuckles: fewer links, "
          "another hand contact point", STAND,
          (_LEFT_HAND, _RIGHT_HAND,
           Move("swing", "LKnee", Pose(-0.13, -0.02, ("kneel", 0.0), 50.0, 60.0),
                released="LFoot", shift=Pose(-0.20, -0.05, ("stand", 0.50), 30.0, 60.0)),
           Move("swing", "RKnee", Pose(-0.10, 0.0, ("top", 0.30), 50.0, 60.0),
                released="RFoot", shift=Pose(-0.11, 0.02, ("kneel", 0.02), 50.0, 60.0))),
          hands="fist"),
    Style("release-before-place", "each foot leaves the floor only 0.3 s before its knee lands: "
          "a short stage with fewer supports", STAND,
          (_LEFT_HAND, _RIGHT_HAND, _LEFT_ELBOW, _RIGHT_ELBOW, _late_release(_LEFT_KNEE, 0.3),
           _late_release(_RIGHT_KNEE, 0.3))),
    Style("lean-start", "the first reach starts from a 30 deg forward trunk lean (no upright start posture)",
          LEAN_START, (_LEFT_HAND, _RIGHT_HAND, _LEFT_ELBOW, _RIGHT_ELBOW, _LEFT_KNEE, _RIGHT_KNEE)),
)}
DEFAULT_STYLE = "classic"


def get_style(name: str) -> Style:
    try:
        return STYLES[name]
    except KeyError:
        raise ConfigError(f"unknown synth style '{name}' (known: {', '.join(STYLES)})") from None
