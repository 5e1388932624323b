"""The synthetic demonstrator: Xsens's 23-segment skeleton, sized from body height, as a Pinocchio model.

Segment lengths and joint heights are fractions of body height H from Winter's
segment-length diagram (D. A. Winter, *Biomechanics and Motor Control of Human
Movement*, 4th ed., 2009, Fig. 4.1, after Drillis & Contini): hip joint at
0.530 H, knee 0.285 H, ankle 0.039 H, shoulder (acromion) 0.818 H, chin 0.870 H,
thigh 0.245 H, shank 0.246 H, foot length 0.152 H, upper arm 0.186 H, forearm
0.146 H, hand 0.108 H, shoulder width 0.259 H, hip width 0.191 H.  Winter does
not split the trunk into the five Xsens spine segments; the split below is our
own (it sums to Winter's hip-to-C7 distance).  Segment masses are the de Leva
(1996, J. Biomech. 29:1223) male fractions of body mass; the body mass itself is
taken from a body-mass index of 23 kg/m².

Frames follow Xsens: in the ``identity`` pose every segment frame is aligned
with the world (X forward, Y left, Z up), arms straight out to the sides with
the palms down, and each segment's origin is the joint that connects it to its
parent.  Each of the 22 joints is a 3-DOF ball joint, modelled in Pinocchio as a
composite of three revolute axes (intrinsic Euler angles, order per joint
below) so that anatomical range-of-motion limits are simple bounds.  The root
(Pelvis) is a free-flyer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

SEGMENTS = [
    "Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head",
    "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
    "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe",
]

# segment -> (parent, joint label); the Pelvis has no joint (it is the root)
PARENT_JOINT = {
    "L5": ("Pelvis", "jL5S1"), "L3": ("L5", "jL4L3"), "T12": ("L3", "jL1T12"),
    "T8": ("T12", "jT9T8"), "Neck": ("T8", "jT1C7"), "Head": ("Neck", "jC1Head"),
    "RightShoulder": ("T8", "jRightT4Shoulder"), "RightUpperArm": ("RightShoulder", "jRightShoulder"),
    "RightForeArm": ("RightUpperArm", "jRightElbow"), "RightHand": ("RightForeArm", "jRightWrist"),
    "LeftShoulder": ("T8", "jLeftT4Shoulder"), "LeftUpperArm": ("LeftShoulder", "jLeftShoulder"),
    "LeftForeArm": ("LeftUpperArm", "jLeftElbow"), "LeftHand": ("LeftForeArm", "jLeftWrist"),
    "RightUpperLeg": ("Pelvis", "jRightHip"), "RightLowerLeg": ("RightUpperLeg", "jRightKnee"),
    "RightFoot": ("RightLowerLeg", "jRightAnkle"), "RightToe": ("RightFoot", "jRightBallFoot"),
    "LeftUpperLeg": ("Pelvis", "jLeftHip"), "LeftLowerLeg": ("LeftUpperLeg", "jLeftKnee"),
    "LeftFoot": ("LeftLowerLeg", "jLeftAnkle"), "LeftToe": ("LeftFoot", "jLeftBallFoot"),
}
JOINTS = [PARENT_JOINT[s][1] for s in SEGMENTS[1:]]

# de Leva (1996) male mass fractions; the trunk's three parts are spread over
# the Xsens spine segments and shoulders, head+neck over Neck and Head.
MASS_FRACTION = {
    "Pelvis": 0.1117, "L5": 0.08165, "L3": 0.08165, "T12": 0.0500, "T8": 0.0896,
    "Neck": 0.0100, "Head": 0.0594, "RightShoulder": 0.0100, "LeftShoulder": 0.0100,
    "RightUpperArm": 0.0271, "RightForeArm": 0.0162, "RightHand": 0.0061,
    "LeftUpperArm": 0.0271, "LeftForeArm": 0.0162, "LeftHand": 0.0061,
    "RightUpperLeg": 0.1416, "RightLowerLeg": 0.0433, "RightFoot": 0.0117, "RightToe": 0.0020,
    "LeftUpperLeg": 0.1416, "LeftLowerLeg": 0.0433, "LeftFoot": 0.0117, "LeftToe": 0.0020,
}
BODY_MASS_INDEX = 23.0  # kg/m², a typical adult: mass = BMI * H²

# Euler axis order of each joint kind (outermost first), and range of motion in
# degrees for the RIGHT side as (lo, hi) per axis in that order.  Left-side
# limits are the mirror image (angles about X and Z change sign).
JOINT_KIND = {
    "jL5S1": "spine", "jL4L3": "spine", "jL1T12": "spine", "jT9T8": "spine",
    "jT1C7": "neck", "jC1Head": "neck",
    "jRightT4Shoulder": "clavicle", "jRightShoulder": "shoulder",
    "jRightElbow": "elbow", "jRightWrist": "wrist",
    "jRightHip": "hip", "jRightKnee": "knee", "jRightAnkle": "ankle", "jRightBallFoot": "ball",
}
KIND_AXES = {
    "spine": ("Y", "X", "Z"), "neck": ("Y", "X", "Z"), "clavicle": ("Y", "X", "Z"),
    "shoulder": ("X", "Z", "Y"), "elbow": ("Z", "Y", "X"), "wrist": ("X", "Z", "Y"),
    "hip": ("Y", "X", "Z"), "knee": ("Y", "X", "Z"), "ankle": ("Y", "X", "Z"), "ball": ("Y", "X", "Z"),
}
KIND_LIMITS_DEG = {
    # spine: flexion is +Y (trunk tips forward); per joint, four joints in series
    "spine": ((-10, 25), (-8, 8), (-10, 10)),
    "neck": ((-30, 40), (-20, 20), (-40, 40)),
    "clavicle": ((-15, 15), (-15, 10), (-20, 20)),
    # right shoulder: +X lowers the arm from the T-pose (90 = hanging), then +Z
    # swings it forward, then Y twists it about the humerus
    "shoulder": ((-40, 100), (-60, 150), (-90, 90)),
    "elbow": ((0, 150), (-90, 90), (-12, 12)),          # +Z flexes the right elbow, Y pronation
    "wrist": ((-70, 80), (-30, 30), (-10, 10)),        # +X flexes towards the palm
    "hip": ((-125, 20), (-35, 40), (-40, 40)),         # -Y is hip flexion, +X adducts the right leg
    "knee": ((0, 150), (-8, 8), (-15, 15)),            # +Y flexes the knee
    "ankle": ((-30, 50), (-25, 25), (-20, 20)),        # -Y dorsiflexes
    "ball": ((-60, 30), (-5, 5), (-5, 5)),
}


def joint_kind(joint: str) -> str:
    return JOINT_KIND[joint.replace("Left", "Right")]


def joint_axes(joint: str) -> tuple[str, str, str]:
    return KIND_AXES[joint_kind(joint)]


def joint_limits_rad(joint: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per Euler axis of a joint, in its axis order; left joints mirrored."""
    limits = np.deg2rad(np.array(KIND_LIMITS_DEG[joint_kind(joint)], dtype=float))
    lo, hi = limits[:, 0].copy(), limits[:, 1].copy()
    if "Left" in joint:
        for i, axis in enumerate(joint_axes(joint)):
            if axis in ("X", "Z"):
                lo[i], hi[i] = -hi[i], -lo[i]
    return lo, hi


@dataclass
class Sphere:
    segment: str
    center: np.ndarray  # in the segment frame, m
    radius: float       # m


@dataclass
class Skeleton:
    """Geometry of one demonstrator in the identity pose, and its Pinocchio model."""

    body_height: float
    body_mass: float
    pelvis_height: float         # hip-joint height standing in the identity pose (m)
    joint_offset: dict           # segment -> position of its joint in the parent frame (m)
    points: dict                 # segment -> {point label: position in the segment frame}
    spheres: list                # collision spheres (the body's volume)
    contact_points: dict         # link -> (segment, position in the segment frame)
    contact_normals: dict        # link -> outward skin normal in the segment frame
    skin_points: dict            # link -> [(segment, position)]: its other skin points that may touch (kept clear)
    markers: dict                # marker name -> (segment, position in the segment frame)
    com_local: dict              # segment -> centre of mass in the segment frame
    model: pin.Model = field(repr=False, default=None)
    frame_id: dict = field(repr=False, default_factory=dict)   # segment -> Pinocchio frame id
    joint_id: dict = field(repr=False, default_factory=dict)   # joint label -> Pinocchio joint id

    @property
    def nq(self) -> int:
        return self.model.nq

    def neutral(self) -> np.ndarray:
        """The identity pose with the pelvis at its standing height."""
        q = pin.neutral(self.model)
        q[2] = self.pelvis_height
        return q

    def q_index(self, joint: str) -> int:
        """Index in q of a joint's first Euler angle."""
        return self.model.idx_qs[self.joint_id[joint]]

    def v_index(self, joint: str) -> int:
        return self.model.idx_vs[self.joint_id[joint]]


def _sgn(side: str) -> float:
    """+1 for the left side (segments extend to +Y), -1 for the right."""
    return 1.0 if side == "Left" else -1.0


def build_skeleton(body_height: float, hands: str = "palm", real: bool = False) -> Skeleton:
    """All geometry of a demonstrator of height ``body_height`` (m), and its Pinocchio model.

    ``hands="fist"``: closed hands that rest on the backs of the curled fingers, under the
    knuckles.  ``real``: contact points where a real body touches, away from the joint
    centres a suit tracks (see ``apply_real_offsets``).
    """
    H = float(body_height)
    s = H / 1.75  # scale for skin thicknesses and radii, 1 at 1.75 m
    off = {}      # segment -> joint position in the parent's frame (identity pose)
    off["L5"] = np.array([0.0, 0.0, 0.066 * H])
    off["L3"] = np.array([0.0, 0.0, 0.054 * H])
    off["T12"] = np.array([0.0, 0.0, 0.048 * H])
    off["T8"] = np.array([0.0, 0.0, 0.048 * H])
    off["Neck"] = np.array([0.0, 0.0, 0.070 * H])       # C7 at 0.816 H
    off["Head"] = np.array([0.0, 0.0, 0.052 * H])       # C1 at 0.868 H, Winter's chin height
    head_top = H - 0.868 * H
    foot_sole = -0.039 * H                               # ankle height above the sole
    for side in ("Right", "Left"):
        g = _sgn(side)
        off[f"{side}Shoulder"] = np.array([0.0, g * 0.016 * H, 0.052 * H])   # glenohumeral at 0.798 H
        off[f"{side}UpperArm"] = np.array([0.0, g * 0.089 * H, 0.0])        # joint centres 0.21 H apart
        off[f"{side}ForeArm"] = np.array([0.0, g * 0.186 * H, 0.0])
        off[f"{side}Hand"] = np.array([0.0, g * 0.146 * H, 0.0])
        off[f"{side}UpperLeg"] = np.array([0.0, g * 0.052 * H, 0.0])        # 0.104 H of Winter's 0.191 H hip width
        off[f"{side}LowerLeg"] = np.array([0.0, 0.0, -0.245 * H])
        off[f"{side}Foot"] = np.array([0.0, 0.0, -0.246 * H])
        off[f"{side}Toe"] = np.array([0.080 * H, 0.0, foot_sole + 0.012 * H])

    points = _anatomical_points(H, s, off, head_top, foot_sole)
    spheres = _collision_spheres(H, s, foot_sole)
    contacts, normals, markers = _contact_points_and_markers(H, s, foot_sole)
    if hands == "fist":
        spheres = make_fists(H, s, spheres, contacts, markers)
    if real:
        apply_real_offsets(s, contacts)
    com = _segment_coms(H, off, head_top, foot_sole)
    skin = _skin_points(H, s, foot_sole, hands)
    sk = Skeleton(H, BODY_MASS_INDEX * H * H, 0.530 * H, off, points, spheres, contacts, normals, skin,
                  markers, com)
    _build_pinocchio(sk)
    return sk


def _anatomical_points(H, s, off, head_top, foot_sole) -> dict:
    """The MVNX ``points`` of each segment: its joints and a few bony landmarks."""
    pts = {seg: {} for seg in SEGMENTS}
    for seg, (parent, joint) in PARENT_JOINT.items():
        pts[parent][joint] = off[seg]
        pts[seg][joint] = np.zeros(3)
    pts["Pelvis"] = {"pHipOrigin": np.zeros(3), **pts["Pelvis"],
                     "pSacrum": np.array([-0.046 * H, 0.0, 0.018 * H])}
    pts["T8"]["pPX"] = np.array([0.062 * H, 0.0, -0.003 * H])
    pts["T8"]["pIJ"] = np.array([0.059 * H, 0.0, 0.059 * H])
    pts["T8"]["pC7SpinalProcess"] = np.array([-0.016 * H, 0.0, 0.070 * H])
    pts["Head"]["pTopOfHead"] = np.array([0.0, 0.0, head_top])
    for side in ("Right", "Left"):
        g = _sgn(side)
        pts[f"{side}Shoulder"][f"p{side}Acromion"] = np.array([0.0, g * 0.106 * H, 0.020 * H])
        pts[f"{side}ForeArm"][f"p{side}Olecranon"] = np.array([-0.030 * s, 0.0, 0.0])
        pts[f"{side}Hand"][f"p{side}TopOfHand"] = np.array([0.0, g * 0.040 * H, -0.006 * s])
        pts[f"{side}Hand"][f"p{side}HandPalm"] = np.array([0.0, g * 0.040 * H, -0.030 * s])
        pts[f"{side}UpperLeg"][f"p{side}Patella"] = np.array([0.050 * s, 0.0, -0.245 * H])
        pts[f"{side}LowerLeg"][f"p{side}TibialTub"] = np.array([0.048 * s, 0.0, -0.030 * s])
        pts[f"{side}Foot"][f"p{side}HeelFoot"] = np.array([-0.030 * H, 0.0, foot_sole])
        pts[f"{side}Foot"][f"p{side}HeelCenter"] = np.array([-0.022 * H, 0.0, foot_sole])
        pts[f"{side}Toe"][f"p{side}Toe"] = np.array([0.042 * H, 0.0, -0.012 * H])
    return pts


def _along(seg, a, b, radii, count) -> list:
    """``count`` spheres evenly from point a to point b with radii tapering as given."""
    out = []
    for i in range(count):
        t = i / (count - 1) if count > 1 else 0.0
        out.append(Sphere(seg, (1 - t) * np.asarray(a, float) + t * np.asarray(b, float),
                          (1 - t) * radii[0] + t * radii[1]))
    return out


def _collision_spheres(H, s, foot_sole) -> list:
    """The body's volume as spheres (segment frame); contact points lie on their surface."""
    sp = []
    sp += _along("Pelvis", [0.0, -0.045 * s, 0.03 * H], [0.0, 0.045 * s, 0.03 * H], (0.10 * s, 0.10 * s), 3)
    for seg, length in (("L5", 0.054), ("L3", 0.048), ("T12", 0.048)):
        sp += _along(seg, [0.005 * H, -0.05 * s, length * H / 2], [0.005 * H, 0.05 * s, length * H / 2],
                     (0.095 * s, 0.095 * s), 2)
    sp += _along("T8", [0.01 * H, -0.07 * s, 0.03 * H], [0.01 * H, 0.07 * s, 0.03 * H], (0.10 * s, 0.10 * s), 3)
    sp.append(Sphere("Neck", np.array([0.0, 0.0, 0.026 * H]), 0.05 * s))
    sp.append(Sphere("Head", np.array([0.01 * H, 0.0, 0.06 * H]), 0.095 * s))
    for side in ("Right", "Left"):
        g = _sgn(side)
        sp += _along(f"{side}UpperArm", [0, g * 0.02 * H, 0], [0, g * 0.17 * H, 0], (0.050 * s, 0.040 * s), 4)
        # forearm and hand have a flat underside (palm side, -Z) in one plane 0.03 s below the
        # wrist axis, so that a pronated forearm and its hand can lie flat on a table together
        under = -0.030 * s
        for i, (y, r) in enumerate(zip(np.linspace(0.02 * s, 0.135 * H, 4), np.linspace(0.030, 0.021, 4) * s)):
            sp.append(Sphere(f"{side}ForeArm", np.array([0.0, g * y, under + r]), r))
        for lateral in (-0.025 * s, 0.0, 0.025 * s):   # a flat hand: three rows across the palm
            for y in np.linspace(0.015 * H, 0.095 * H, 3):
                r = 0.012 * s
                sp.append(Sphere(f"{side}Hand", np.array([lateral, g * y, under + r]), r))
        # the thigh stops short of the knee so that a kneeling shin touches first
        sp += _along(f"{side}UpperLeg", [0, 0, -0.04 * H], [0, 0, -0.225 * H], (0.080 * s, 0.050 * s), 4)
        sp += _along(f"{side}LowerLeg", [0, 0, -0.030 * s], [0, 0, -0.225 * H], (0.048 * s, 0.035 * s), 4)
        r_foot = 0.022 * s
        sp += _along(f"{side}Foot", [-0.022 * H + 0.004 * s, 0, foot_sole + r_foot],
                     [0.075 * H, 0, foot_sole + r_foot], (r_foot, r_foot), 4)
        sp.append(Sphere(f"{side}Foot", np.array([0.0, 0.0, 0.0]), 0.035 * s))   # the ankle
        sp.append(Sphere(f"{side}Toe", np.array([0.022 * H, 0.0, -0.012 * H + 0.010 * s]), 0.010 * s))
    return sp


def _contact_points_and_markers(H, s, foot_sole):
    """Contact points (on the skin, where the link touches) and skin markers 1-3 cm from them.

    - Foot: the sole under the heel centre (Xsens ``pHeelCenter``); marker on the back of the heel.
    - Hand: the palm, 0.04 H from the wrist; marker on the back of the hand above it.
    - Elbow: the underside (palm side) of the forearm 2.5 cm below the elbow
      joint, where a pronated forearm rests on a table; marker on the ulnar
      side of the olecranon.
    - Knee: the front of the shin just below the patella (tibial tuberosity);
      marker on the patella (carried by the shank, which it follows closely).
    """
    contacts, normals, markers = {}, {}, {}
    for side, tag in (("Right", "R"), ("Left", "L")):
        g = _sgn(side)
        contacts[f"{tag}Foot"] = (f"{side}Foot", np.array([-0.022 * H, 0.0, foot_sole]))
        normals[f"{tag}Foot"] = np.array([0.0, 0.0, -1.0])
        markers[f"{tag}Heel"] = (f"{side}Foot", np.array([-0.030 * H - 0.007, 0.0, foot_sole + 0.014]))
        contacts[f"{tag}Hand"] = (f"{side}Hand", np.array([0.0, g * 0.040 * H, -0.030 * s]))
        normals[f"{tag}Hand"] = np.array([0.0, 0.0, -1.0])
        markers[f"{tag}HandBack"] = (f"{side}Hand", np.array([0.0, g * (0.040 * H - 0.004), -0.003 * s]))
        contacts[f"{tag}Elbow"] = (f"{side}ForeArm", np.array([0.0, g * 0.025 * s, -0.030 * s]))
        normals[f"{tag}Elbow"] = np.array([0.0, 0.0, -1.0])
        markers[f"{tag}Olecranon"] = (f"{side}ForeArm", np.array([-0.020 * s, g * 0.030 * s, -0.028 * s]))
        contacts[f"{tag}Knee"] = (f"{side}LowerLeg", np.array([0.048 * s, 0.0, -0.030 * s]))
        normals[f"{tag}Knee"] = np.array([1.0, 0.0, 0.0])
        markers[f"{tag}Patella"] = (f"{side}LowerLeg", np.array([0.060 * s, 0.0, -0.008 * s]))
    return contacts, normals, markers


def _skin_points(H, s, foot_sole, hands) -> dict:
    """Per link, the other points of its skin a contact detector may find lowest (kept clear while it is free).

    The places a link's bone geometry can touch besides its contact point: the
    ball and toes of a foot, the wrist and fingers (or knuckles) of a hand, the
    forearm's underside a third of the way to the wrist, the front of the shin a
    third of the way to the ankle.  A link that is not in contact keeps all of
    them ``synth.clearance_m`` from every surface, so that no part of it rests
    on one unless the truth says so.
    """
    under = -0.030 * s
    skin = {}
    for side, tag in (("Right", "R"), ("Left", "L")):
        g = _sgn(side)
        skin[f"{tag}Foot"] = [(f"{side}Foot", np.array([0.075 * H, 0.0, foot_sole])),
                              (f"{side}Toe", np.array([0.022 * H, 0.0, -0.012 * H]))]
        reach = 0.062 * H if hands == "fist" else 0.095 * H
        skin[f"{tag}Hand"] = [(f"{side}Hand", np.array([0.0, 0.0, under])),
                              (f"{side}Hand", np.array([0.0, g * reach, under]))]
        skin[f"{tag}Elbow"] = [(f"{side}ForeArm", np.array([0.0, g * 0.35 * 0.146 * H, under]))]
        skin[f"{tag}Knee"] = [(f"{side}LowerLeg", np.array([0.048 * s, 0.0, -0.35 * 0.246 * H]))]
    return skin


def make_fists(H, s, spheres, contacts, markers) -> list:
    """Curl the fingers: the hand ends at the knuckles and rests on the curled fingers below them."""
    under = -0.030 * s
    r = 0.012 * s
    knuckles = 0.062 * H
    kept = [sp for sp in spheres if not (sp.segment.endswith("Hand") and abs(sp.center[1]) > 0.08 * H)]
    for side, tag in (("Right", "R"), ("Left", "L")):
        g = _sgn(side)
        kept.append(Sphere(f"{side}Hand", np.array([0.0, g * knuckles, under + r]), r))
        contacts[f"{tag}Hand"] = (f"{side}Hand", np.array([0.0, g * knuckles, under]))
        markers[f"{tag}HandBack"] = (f"{side}Hand", np.array([0.0, g * (knuckles - 0.004), -0.003 * s]))
    return kept


REAL_KNEE_DEPTH_M = 0.13    # knee joint centre to the resting shin front (real kneeling: 10-16 cm)
REAL_SOLE_GAP_M = 0.03      # the suit's sole point above the floor while standing (real: 2-4.4 cm)


def apply_real_offsets(s, contacts) -> None:
    """Move the knee and foot contact points away from the joints, as on real bodies.

    A kneeling person rests on the front of the shin well below the joint, so the knee
    joint centre sits 10-16 cm above the surface; a standing foot's tracked sole sits a
    few centimetres above the floor (shoe, soft tissue, the suit's foot model).
    """
    for side, tag in (("Right", "R"), ("Left", "L")):
        contacts[f"{tag}Knee"] = (f"{side}LowerLeg", np.array([REAL_KNEE_DEPTH_M * s, 0.0, -0.030 * s]))
        seg, heel = contacts[f"{tag}Foot"]
        contacts[f"{tag}Foot"] = (seg, heel - np.array([0.0, 0.0, REAL_SOLE_GAP_M * s]))


def _segment_coms(H, off, head_top, foot_sole) -> dict:
    """Segment centres of mass in the segment frame: 45 % along limbs, mid-segment elsewhere."""
    distal = {}
    for seg, (parent, _) in PARENT_JOINT.items():
        distal.setdefault(parent, off[seg])
    distal["Head"] = np.array([0.0, 0.0, head_top])
    com = {}
    for seg in SEGMENTS:
        if seg.endswith("Hand"):
            com[seg] = 0.5 * np.array([0.0, _sgn(seg[:-4]) * 0.108 * H, 0.0])
        elif seg.endswith("Toe"):
            com[seg] = np.array([0.02 * H, 0.0, -0.006 * H])
        elif seg.endswith("Foot"):
            com[seg] = np.array([0.03 * H, 0.0, foot_sole * 0.6])
        elif seg == "Pelvis":
            com[seg] = np.array([0.0, 0.0, 0.03 * H])
        else:
            com[seg] = 0.45 * distal[seg]
    return com


def _build_pinocchio(sk: Skeleton) -> None:
    """A free-flyer Pelvis and 22 composite (Euler) joints; one BODY frame per segment."""
    model = pin.Model()
    model.name = "xsens_human"
    axis_joint = {"X": pin.JointModelRX, "Y": pin.JointModelRY, "Z": pin.JointModelRZ}
    parent_id = {}
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    parent_id["Pelvis"] = root
    lower = np.full(7, -np.inf)
    upper = np.full(7, np.inf)
    for seg in SEGMENTS:
        if seg != "Pelvis":
            parent, joint = PARENT_JOINT[seg]
            composite = pin.JointModelComposite(3)
            for axis in joint_axes(joint):
                composite.addJoint(axis_joint[axis]())
            jid = model.addJoint(parent_id[parent], composite,
                                 pin.SE3(np.eye(3), sk.joint_offset[seg]), joint)
            sk.joint_id[joint] = jid
            parent_id[seg] = jid
            lo, hi = joint_limits_rad(joint)
            lower = np.concatenate([lower, lo])
            upper = np.concatenate([upper, hi])
        mass = MASS_FRACTION[seg] * sk.body_mass
        inertia = pin.Inertia.FromSphere(mass, 0.05)
        inertia = pin.Inertia(mass, sk.com_local[seg], inertia.inertia)
        model.appendBodyToJoint(parent_id[seg], inertia, pin.SE3.Identity())
        sk.frame_id[seg] = model.addFrame(
            pin.Frame(seg, parent_id[seg], 0, pin.SE3.Identity(), pin.FrameType.BODY))
    model.lowerPositionLimit = lower
    model.upperPositionLimit = upper
    sk.model = model
