"""Contact sequences with a known answer: a made-up 9-stage climb as marker tracks, and the sample demo's
sequence C0..C8 with the transition (support, high / low priority, reference) each stage must give."""

import numpy as np

from schemas import LINKS
from stages.contacts.analysis import LinkTrack

BOX = (0.8, 3.8, 0.65)
RATE = 100.0
H = BOX[2]

# Where each link rests (obstacle frame) and the touchdown / release times of the climb:
# C0 {LF,RF} -> +LH 1.5 -> +RH 3.0 -> +LE 4.5 -> +RE 6.0 -> -LF 7.0 -> +LK 8.5 -> -RF 9.5 -> +RK 11.0
REST = {"LFoot": (-0.25, 0.12, 0.0), "RFoot": (-0.25, -0.12, 0.0), "LHand": (0.30, 0.20, H),
        "RHand": (0.30, -0.20, H), "LElbow": (0.08, 0.22, H), "RElbow": (0.08, -0.22, H),
        "LKnee": (0.10, 0.10, H), "RKnee": (0.10, -0.10, H)}
CONTACT = {"LFoot": [(0.0, 7.0)], "RFoot": [(0.0, 9.5)], "LHand": [(1.5, 13.0)], "RHand": [(3.0, 13.0)],
           "LElbow": [(4.5, 13.0)], "RElbow": [(6.0, 13.0)], "LKnee": [(8.5, 13.0)], "RKnee": [(11.0, 13.0)]}
TRUE_BOUNDARIES = [1.5, 3.0, 4.5, 6.0, 7.0, 8.5, 9.5, 11.0]
MOVE_S, LIFT_M = 0.6, 0.25


def smoothstep(s):
    s = np.clip(s, 0, 1)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def climb_tracks(noise_m=0.002, standoff_m=0.02, seed=0, gaps=None, duration=13.0):
    """Tracks of a skin marker ``standoff_m`` above each contact point; links move 25 cm in 0.6 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration, 1 / RATE)
    tracks = {}
    for link in LINKS:
        away = np.ones_like(t)
        for on, off in CONTACT[link]:
            arriving = smoothstep((on - t) / MOVE_S) if on > 0 else np.zeros_like(t)
            leaving = smoothstep((t - off) / MOVE_S) if off < duration else np.zeros_like(t)
            away = np.minimum(away, np.where(t < on, arriving, np.where(t > off, leaving, 0.0)))
        rest = np.array(REST[link])
        lift = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2) if rest[2] > 0 else np.array([0.0, 0.0, 1.0])
        points = rest + np.array([0, 0, standoff_m]) + away[:, None] * LIFT_M * lift
        points += rng.normal(0, noise_m, points.shape)
        for gap_link, a, b in gaps or ():
            if gap_link == link:
                points[(t >= a) & (t < b)] = np.nan
        tracks[link] = LinkTrack(points, np.where(np.isnan(points[:, 0]), "none", "markers").astype(object))
    return t, tracks


# The sample demo's sequence, C0..C8, and the table each transition must give.
SEQUENCE = [
    {"LFoot", "RFoot"},
    {"LFoot", "RFoot", "LHand"},
    {"LFoot", "RFoot", "LHand", "RHand"},
    {"LFoot", "RFoot", "LHand", "RHand", "LElbow"},
    {"LFoot", "RFoot", "LHand", "RHand", "LElbow", "RElbow"},
    {"RFoot", "LHand", "RHand", "LElbow", "RElbow"},
    {"RFoot", "LHand", "RHand", "LElbow", "RElbow", "LKnee"},
    {"LHand", "RHand", "LElbow", "RElbow", "LKnee"},
    {"LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee"},
]
# stage: (support, added, removed, reference, high, low)
EXPECTED = [
    ({"LFoot", "RFoot"}, set(), set(), "RFoot", {"LFoot", "RFoot"}, set()),
    ({"LFoot", "RFoot"}, {"LHand"}, set(), "RFoot", {"LFoot", "RFoot"}, {"LHand"}),
    ({"LFoot", "RFoot", "LHand"}, {"RHand"}, set(), "RFoot", {"LFoot", "RFoot", "LHand"}, {"RHand"}),
    (SEQUENCE[2], {"LElbow"}, set(), "RFoot", {"LFoot", "RFoot", "RHand"}, {"LElbow"}),
    (SEQUENCE[3], {"RElbow"}, set(), "RFoot", {"LFoot", "RFoot", "LElbow"}, {"RElbow"}),
    (SEQUENCE[5], set(), {"LFoot"}, "RFoot", {"RFoot", "LElbow", "RElbow"}, set()),
    (SEQUENCE[5], {"LKnee"}, set(), "RFoot", {"RFoot", "LElbow", "RElbow"}, {"LKnee"}),
    (SEQUENCE[7], set(), {"RFoot"}, "LKnee", {"LElbow", "RElbow", "LKnee"}, set()),
    (SEQUENCE[7], {"RKnee"}, set(), "LKnee", {"LElbow", "RElbow", "LKnee"}, {"RKnee"}),
]
