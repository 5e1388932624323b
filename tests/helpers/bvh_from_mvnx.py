"""A BVH file of an MVNX take: the same 23 segments and motion, for tests that compare the two suit formats.

Each segment becomes a BVH joint named as the segment (the ``xsens_segments`` style of models/bvh_skeletons.yaml),
its OFFSET the segment origin in its parent's frame (constant: MVN segments are rigid), in centimetres; the
Pelvis carries position channels; every joint rotates by ZXY channels (the local rotation parent^T · child).
In the rest pose (every rotation zero) each segment frame is the world frame: Xsens's identity pose, a T-pose.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcplan.synth.skeleton import PARENT_JOINT
from stages.ingest.mvnx import read_mvnx

CM = 100.0
LEAF_END_CM = {"Head": (0.0, 0.0, 15.0), "LeftHand": (0.0, 8.0, 0.0), "RightHand": (0.0, -8.0, 0.0),
               "LeftToe": (5.0, 0.0, 0.0), "RightToe": (5.0, 0.0, 0.0)}


def _children(parent: str) -> list[str]:
    return [child for child, (p, _) in PARENT_JOINT.items() if p == parent]


def _depth_first(name: str = "Pelvis") -> list[str]:
    return [name] + [s for child in _children(name) for s in _depth_first(child)]


def write_bvh_from_mvnx(mvnx: Path, bvh: Path) -> dict[str, float]:
    """Write ``bvh`` from ``mvnx``; returns the largest change of each segment's offset over the take (m), which
    says how rigid the source was."""
    rec = read_mvnx(mvnx, streams=("orientation", "position"))
    index = {name: k for k, name in enumerate(rec.segments)}
    pos, quat = rec.segment_stream("position"), rec.segment_stream("orientation")  # quaternions w, x, y, z
    rot = {s: Rotation.from_quat(quat[:, index[s]][:, [1, 2, 3, 0]]) for s in rec.segments}
    order = _depth_first()
    offsets, spread = {}, {}
    for s in order[1:]:
        parent = PARENT_JOINT[s][0]
        local = rot[parent].inv().apply(pos[:, index[s]] - pos[:, index[parent]])
        offsets[s], spread[s] = local[0], float(np.abs(local - local[0]).max())
    lines = ["HIERARCHY"]

    def joint(name: str, depth: int) -> None:
        pad = "\t" * depth
        head = "ROOT" if name == "Pelvis" else "JOINT"
        offset = np.zeros(3) if name == "Pelvis" else offsets[name] * CM
        channels = ("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if name == "Pelvis"
                    else "3 Zrotation Xrotation Yrotation")
        lines.extend([f"{pad}{head} {name}", f"{pad}{{", f"{pad}\tOFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}",
                      f"{pad}\tCHANNELS {channels}"])
        for child in _children(name):
            joint(child, depth + 1)
        if name in LEAF_END_CM:
            end = LEAF_END_CM[name]
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {end[0]} {end[1]} {end[2]}", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    joint("Pelvis", 0)
    columns = [pos[:, index["Pelvis"]] * CM, rot["Pelvis"].as_euler("ZXY", degrees=True)]
    for s in order[1:]:
        local = rot[PARENT_JOINT[s][0]].inv() * rot[s]
        columns.append(local.as_euler("ZXY", degrees=True))
    motion = np.column_stack(columns)
    lines += ["MOTION", f"Frames: {rec.n_frames}", f"Frame Time: {1.0 / rec.frame_rate:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    Path(bvh).write_text("\n".join(lines) + "\n")
    return spread
