"""Write an Xsens MVNX v4 file the way MVN 2019+ exports it.

Layout (as in real exports): an XML declaration, the commented-out DOCTYPE,
``<mvnx>`` in the namespace http://www.xsens.com/mvn/mvnx with ``<mvn>``,
``<comment>`` and ``<subject>``; the subject holds the 23 ``segments`` (with
their ``points``), the ``sensors``, the 22 ``joints`` (connector1/connector2),
the ``footContactDefinition`` and the ``frames``: ``identity``, ``tpose`` and
``tpose-isb`` (orientation and position only, no ``index``), then the
``normal`` frames.  Numbers are written with six decimals, as MVN does.

Per normal frame, with 23 segments in file order:

- ``orientation``: 4 x 23, quaternions w, x, y, z of each segment frame in the
  Xsens world (Z up).
- ``position``, ``velocity``, ``acceleration``: 3 x 23, the segment origin (m,
  m/s, m/s²; central differences over the frames).
- ``angularVelocity``, ``angularAcceleration``: 3 x 23, world frame (rad/s, rad/s²).
- ``footContacts``: LeftFoot_Heel, LeftFoot_Toe, RightFoot_Heel, RightFoot_Toe (0/1).
- ``jointAngle``: 3 x 22, degrees, computed as follows.  For a joint between
  parent segment P and child C, R = R_P^T R_C (world orientations; R = I in
  the identity pose, where every segment frame is aligned with the world).
  R is re-expressed in ISB axes, x forward, y up, z to the right:
  R_isb = A^T R A with A = [[1,0,0],[0,0,-1],[0,1,0]] (columns: the ISB axes
  in the Xsens segment axes X forward, Y left, Z up).  R_isb is decomposed as
  intrinsic Z-X-Y Euler angles, R_isb = Rz(a) Rx(b) Ry(c), and the triple is
  written as (b, c, a): the angles about the ISB x, y and z axes, i.e.
  abduction/adduction, internal/external rotation, flexion/extension, for
  both sides alike (no left/right sign mirroring).
- ``centerOfMass``: 3 numbers, the body's centre of mass (m).
"""

from __future__ import annotations

import zlib

import numpy as np
from scipy.spatial.transform import Rotation

from mcplan.synth.skeleton import JOINTS, PARENT_JOINT, SEGMENTS

NAMESPACE = "http://www.xsens.com/mvn/mvnx"
SENSORS = ["Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
           "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand", "RightUpperLeg", "RightLowerLeg",
           "RightFoot", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot"]
ISB_AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def joint_angles_deg(R_segments: np.ndarray) -> np.ndarray:
    """(N, 23, 3, 3) world rotations -> (N, 22, 3) joint angles as documented above."""
    index = {s: i for i, s in enumerate(SEGMENTS)}
    out = np.empty(R_segments.shape[:1] + (len(JOINTS), 3))
    for j, seg in enumerate(SEGMENTS[1:]):
        parent = PARENT_JOINT[seg][0]
        R = np.einsum("nji,njk->nik", R_segments[:, index[parent]], R_segments[:, index[seg]])
        R_isb = ISB_AXES.T @ R @ ISB_AXES
        zxy = Rotation.from_matrix(R_isb).as_euler("ZXY", degrees=True)   # (a, b, c)
        out[:, j] = zxy[:, [1, 2, 0]]
    return out


def _fmt(values) -> str:
    return " ".join(f"{v:.6f}" for v in np.ravel(values)).replace("-0.000000", "0.000000")


def _timecode(seconds: float, rate: float) -> str:
    frames = int(round(seconds * rate))
    per_second = int(round(rate))
    s, ff = divmod(frames, per_second)
    m, ss = divmod(s, 60)
    hh, mm = divmod(m, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}"


def write_mvnx(path, sk, rate: float, start_epoch_ms: int, start_clock_s: float, rec_date: str,
               identity: dict, frames: dict, subject_label: str = "Demonstrator") -> None:
    """Write the file.  ``identity``: positions (23,3) of the identity pose; ``frames``: arrays
    ``orientation`` (N,23,4 wxyz), ``position`` (N,23,3), ``foot_contacts`` (N,4), ``com`` (N,3)."""
    dt = 1.0 / rate
    pos = frames["position"]
    quat = frames["orientation"]
    n = len(pos)
    R = Rotation.from_quat(quat.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(n, 23, 3, 3)
    vel = np.gradient(pos, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    omega = _angular_velocity(R, dt)
    alpha = np.gradient(omega, dt, axis=0)
    angles = joint_angles_deg(R)

    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           "<!-- Uncomment this part to use the DTD. This is disabled by default because some "
           "applications (ie Microsoft Excel) refuse to load XML files with a DTD definion.",
           '<!DOCTYPE mvnx SYSTEM "http://www.xsens.com/mvn/mvnx/schema.dtd">', "-->",
           f'<mvnx xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xmlns="{NAMESPACE}" '
           f'xsi:schemaLocation="{NAMESPACE} {NAMESPACE}/schema.xsd" version="4">',
           '\t<mvn version="2019.2.1" build="Version 2019.2.1. Build 6101. Date 2019-10-15. Revision 106425."/>',
           "\t<comment>synthetic climbing demonstration (mcplan synth)</comment>",
           f'\t<subject label="{subject_label}" torsoColor="#ea6852" frameRate="{rate:g}" segmentCount="23" '
           f'recDate="{rec_date}" originalFilename="{subject_label}-001.mvn" configuration="FullBody" '
           'userScenario="multiLevel" processingQuality="HD">',
           "\t\t<comment></comment>", "\t\t<segments>"]
    for i, seg in enumerate(SEGMENTS, start=1):
        out.append(f'\t\t\t<segment label="{seg}" id="{i}">')
        out.append("\t\t\t\t<points>")
        for label, p in sk.points[seg].items():
            out += [f'\t\t\t\t\t<point label="{label}">', f"\t\t\t\t\t\t<pos_b>{_fmt(p)}</pos_b>",
                    "\t\t\t\t\t</point>"]
        out += ["\t\t\t\t</points>", "\t\t\t</segment>"]
    out.append("\t\t</segments>")
    out.append("\t\t<sensors>")
    out += [f'\t\t\t<sensor label="{s}"/>' for s in SENSORS]
    out.append("\t\t</sensors>")
    out.append("\t\t<joints>")
    for seg in SEGMENTS[1:]:
        parent, joint = PARENT_JOINT[seg]
        out += [f'\t\t\t<joint label="{joint}">', f"\t\t\t\t<connector1>{parent}/{joint}</connector1>",
                f"\t\t\t\t<connector2>{seg}/{joint}</connector2>", "\t\t\t</joint>"]
    out.append("\t\t</joints>")
    out.append("\t\t<footContactDefinition>")
    for i, label in enumerate(("LeftFoot_Heel", "LeftFoot_Toe", "RightFoot_Heel", "RightFoot_Toe")):
        out.append(f'\t\t\t<contactDefinition label="{label}" index="{i}"/>')
    out.append("\t\t</footContactDefinition>")
    out.append(f'\t\t<frames segmentCount="23" sensorCount="{len(SENSORS)}" jointCount="22">')
    for kind, orient in (("identity", None), ("tpose", None), ("tpose-isb", _tpose_isb())):
        q = np.tile([1.0, 0.0, 0.0, 0.0], (23, 1)) if orient is None else orient
        out += [f'\t\t\t<frame time="0" tc="00:00:00:00" ms="0" type="{kind}">',
                f"\t\t\t\t<orientation>{_fmt(q)}</orientation>",
                f"\t\t\t\t<position>{_fmt(identity)}</position>", "\t\t\t</frame>"]
    body = []
    for k in range(n):
        t = k * dt
        body += [f'\t\t\t<frame time="{int(round(t * 1000))}" index="{k}" '
                 f'tc="{_timecode(start_clock_s + t, rate)}" ms="{start_epoch_ms + int(round(t * 1000))}" '
                 'type="normal">',
                 f"\t\t\t\t<orientation>{_fmt(quat[k])}</orientation>",
                 f"\t\t\t\t<position>{_fmt(pos[k])}</position>",
                 f"\t\t\t\t<velocity>{_fmt(vel[k])}</velocity>",
                 f"\t\t\t\t<acceleration>{_fmt(acc[k])}</acceleration>",
                 f"\t\t\t\t<angularVelocity>{_fmt(omega[k])}</angularVelocity>",
                 f"\t\t\t\t<angularAcceleration>{_fmt(alpha[k])}</angularAcceleration>",
                 f"\t\t\t\t<footContacts>{' '.join(str(int(c)) for c in frames['foot_contacts'][k])}"
                 "</footContacts>",
                 f"\t\t\t\t<jointAngle>{_fmt(angles[k])}</jointAngle>",
                 f"\t\t\t\t<centerOfMass>{_fmt(frames['com'][k])}</centerOfMass>",
                 "\t\t\t</frame>"]
    out += body
    out += ["\t\t</frames>", "\t</subject>",
            f'\t<securityCode code="{zlib.crc32(chr(10).join(body).encode()):08x}"/>', "</mvnx>", ""]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(out))


def _angular_velocity(R: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity of each segment by central differences of orientation."""
    n = len(R)
    omega = np.zeros(R.shape[:2] + (3,))
    if n < 2:
        return omega
    for i in range(R.shape[1]):
        rot = Rotation.from_matrix(R[:, i])
        step = (rot[1:] * rot[:-1].inv()).as_rotvec() / dt       # between consecutive frames
        omega[1:-1, i] = 0.5 * (step[1:] + step[:-1])
        omega[0, i], omega[-1, i] = step[0], step[-1]
    return omega


def _tpose_isb() -> np.ndarray:
    """Orientations of the T-pose in MVN's ISB-aligned frames: the arm segments turned about X."""
    q = np.tile([1.0, 0.0, 0.0, 0.0], (23, 1))
    half = np.sqrt(0.5)
    for i, seg in enumerate(SEGMENTS):
        if seg.startswith("Right") and any(seg.endswith(p) for p in ("UpperArm", "ForeArm", "Hand")):
            q[i] = [half, -half, 0.0, 0.0]
        elif seg.startswith("Left") and any(seg.endswith(p) for p in ("UpperArm", "ForeArm", "Hand")):
            q[i] = [half, half, 0.0, 0.0]
    return q
