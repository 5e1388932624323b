"""Small BVH files with a known skeleton, written the way exporters write them.

A skeleton is a nested list ``(name, offset, channels, children)``; an End Site
is ``("End Site", offset, [], [])``.  Motion is a dict joint name -> (n, k)
array of that joint's channel values in its channel order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROT_ZYX = ["Zrotation", "Yrotation", "Xrotation"]
ROT_XYZ = ["Xrotation", "Yrotation", "Zrotation"]
POS = ["Xposition", "Yposition", "Zposition"]


def _end(offset):
    return ("End Site", offset, [], [])


def _chain(names, offsets, channels, end_offset):
    """A serial chain: each joint the only child of the one before."""
    node = _end(end_offset)
    for name, offset in reversed(list(zip(names, offsets))):
        node = (name, offset, list(channels), [node])
    return node


def _side(sign: float, names_arm, names_leg, channels, scale=1.0):
    s = scale
    arm = _chain(names_arm, [(sign * 1.5 * s, 6 * s, 0), (sign * 5 * s, 0, 0), (sign * 11 * s, 0, 0),
                             (sign * 9.5 * s, 0, 0)], channels, (sign * 3 * s, 0, 0))
    leg = _chain(names_leg, [(sign * 3.5 * s, -3 * s, 0), (0, -17 * s, 0), (0, -16.5 * s, 0),
                             (0, -2.5 * s, 5 * s)], channels, (0, 0, 2 * s))
    return arm, leg


def cmu_skeleton(rot=ROT_ZYX):
    """CMU names (LowerBack, Neck1, LHipJoint), inches, Y-up, facing +Z: 68 in (1.73 m) tall."""
    l_arm, l_leg = _side(1.0, ["LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"],
                         ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"], rot)
    r_arm, r_leg = _side(-1.0, ["RightShoulder", "RightArm", "RightForeArm", "RightHand"],
                         ["RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"], rot)
    head = _chain(["Neck", "Neck1", "Head"], [(0, 8, 0), (0, 2, 0), (0, 2, 0)], rot, (0, 7, 0))
    spine1 = ("Spine1", (0, 8, 0), list(rot), [head, l_arm, r_arm])
    spine = ("Spine", (0, 2, 0), list(rot), [spine1])
    lower_back = ("LowerBack", (0, 0, 0), list(rot), [spine])
    l_hip = ("LHipJoint", (0, 0, 0), list(rot), [l_leg])
    r_hip = ("RHipJoint", (0, 0, 0), list(rot), [r_leg])
    return ("Hips", (0, 0, 0), POS + list(rot), [l_hip, r_hip, lower_back])


def motionbuilder_skeleton(prefix="Character1_", rot=ROT_XYZ, scale=2.54):
    """MotionBuilder (HumanIK) names with a namespace, centimetres, Y-up; 6 channels on the left forearm."""
    s = scale
    p = prefix
    l_arm, l_leg = _side(1.0, [p + "LeftShoulder", p + "LeftArm", p + "LeftForeArm", p + "LeftHand"],
                         [p + "LeftUpLeg", p + "LeftLeg", p + "LeftFoot", p + "LeftToeBase"], rot, s)
    r_arm, r_leg = _side(-1.0, [p + "RightShoulder", p + "RightArm", p + "RightForeArm", p + "RightHand"],
                         [p + "RightUpLeg", p + "RightLeg", p + "RightFoot", p + "RightToeBase"], rot, s)
    l_arm = _with_position_channels(l_arm, p + "LeftForeArm")
    head = _chain([p + "Neck", p + "Head"], [(0, 6 * s, 0), (0, 4 * s, 0)], rot, (0, 7 * s, 0))
    spine2 = (p + "Spine2", (0, 5 * s, 0), list(rot), [head, l_arm, r_arm])
    spine1 = (p + "Spine1", (0, 5 * s, 0), list(rot), [spine2])
    spine = (p + "Spine", (0, 2 * s, 0), list(rot), [spine1])
    return (p + "Hips", (0, 0, 0), POS + list(rot), [l_leg, r_leg, spine])


def _with_position_channels(node, name):
    joint, offset, channels, children = node
    children = [_with_position_channels(c, name) for c in children]
    if joint == name:
        channels = POS + channels
    return (joint, offset, channels, children)


def joints_in_order(node, out=None):
    """(name, channels) of every joint with channels, in file order."""
    out = [] if out is None else out
    name, _, channels, children = node
    if name != "End Site":
        out.append((name, channels))
    for child in children:
        joints_in_order(child, out)
    return out


def hierarchy_text(node, depth=0, root=True) -> list[str]:
    name, offset, channels, children = node
    pad = "\t" * depth
    head = "End Site" if name == "End Site" else ("ROOT " if root else "JOINT ") + name
    lines = [pad + head, pad + "{", pad + "\tOFFSET " + " ".join(f"{v:.6f}" for v in offset)]
    if channels:
        lines.append(pad + f"\tCHANNELS {len(channels)} " + " ".join(channels))
    for child in children:
        lines += hierarchy_text(child, depth + 1, root=False)
    lines.append(pad + "}")
    return lines


def motion_rows(skeleton, motion: dict, n_frames: int) -> np.ndarray:
    """The (n, channels) motion rows: each joint's values from ``motion``, zeros elsewhere."""
    columns = []
    for name, channels in joints_in_order(skeleton):
        values = np.asarray(motion.get(name, np.zeros((n_frames, len(channels)))), dtype=float)
        columns.append(values.reshape(n_frames, len(channels)))
    return np.concatenate(columns, axis=1)


def write_bvh(path: Path, skeleton, motion: dict | None = None, *, n_frames=3, frame_time="0.008333",
              newline="\n") -> Path:
    rows = motion_rows(skeleton, motion or {}, n_frames)
    lines = ["HIERARCHY"] + hierarchy_text(skeleton) + ["MOTION", f"Frames: {n_frames}", f"Frame Time: {frame_time}"]
    lines += [" ".join(f"{v:.10f}" for v in row) for row in rows]
    Path(path).write_text(newline.join(lines) + newline, newline="")
    return Path(path)


# Y-up file axes -> Z-up file axes (x stays, y becomes z, z becomes -y): p_z = T p_y
Y_TO_Z = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
_CHANNEL_Y_TO_Z = {"X": ("X", 1.0), "Y": ("Z", 1.0), "Z": ("Y", -1.0)}


def z_up(skeleton, motion: dict):
    """The same skeleton and motion expressed in Z-up file axes (channel names and signs remapped)."""
    def convert(node):
        name, offset, channels, children = node
        new_channels = [_CHANNEL_Y_TO_Z[c[0]][0] + c[1:] for c in channels]
        return (name, tuple(Y_TO_Z @ np.asarray(offset, dtype=float)), new_channels, [convert(c) for c in children])

    signs = {name: np.array([_CHANNEL_Y_TO_Z[c[0]][1] for c in channels])
             for name, channels in joints_in_order(skeleton)}
    return convert(skeleton), {name: np.asarray(v) * signs[name] for name, v in motion.items()}
