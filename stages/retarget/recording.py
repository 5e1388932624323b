"""retarget.mcap: COMAN playing the demonstration, for Foxglove.

Every link's pose (Pinocchio forward kinematics of the retargeted joints on
the scaled pelvis trajectory) as foxglove.FrameTransforms, each relative to
its URDF parent link and the root (Waist) in the robot obstacle frame, the joints as foxglove.JointStates, and the robot obstacle
with the contact references as one foxglove.SceneUpdate.  Frames are
decimated to ``rate_hz``; log times are the recording's own time axis.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import schemas.retarget as S
from mcplan.mcap_io import FoxgloveMcapWriter, color, frame_transform, pose, stamp, vec3


def decimated_frames(time_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of frames at most ``rate_hz`` apart in time (always the first and the last)."""
    if rate_hz <= 0:
        return np.arange(len(time_s))
    slot = np.floor((time_s - time_s[0]) * rate_hz + 1e-9).astype(np.int64)
    keep = np.flatnonzero(np.r_[True, np.diff(slot) > 0])
    return np.unique(np.r_[keep, len(time_s) - 1])


def write_mcap(path, robot, time_s, joints, base_pos, base_quat, refs, obstacle_size, rate_hz, metadata=None):
    model = robot.model
    data = model.createData()
    tree = link_tree(model)
    t0 = float(time_s[0])
    with FoxgloveMcapWriter(path, metadata=metadata) as writer:
        writer.write(S.TOPIC_SCENE, "foxglove.SceneUpdate", 0.0, _scene(refs, obstacle_size))
        for i in decimated_frames(time_s, rate_hz):
            t = float(time_s[i]) - t0
            q = robot.q_from_joints(base_pos[i], base_quat[i], joints[i])
            pin.framesForwardKinematics(model, data, q)
            transforms = []
            for f, parent in tree:
                placement = data.oMf[f] if parent is None else data.oMf[parent].actInv(data.oMf[f])
                transforms.append(frame_transform(t, S.WORLD_FRAME if parent is None else model.frames[parent].name,
                                                  model.frames[f].name, placement.translation,
                                                  _wxyz(placement.rotation)))
            writer.write(S.TOPIC_LINKS, "foxglove.FrameTransforms", t, {"transforms": transforms})
            writer.write(S.TOPIC_JOINTS, "foxglove.JointStates", t, {
                "timestamp": stamp(t),
                "joints": [{"name": n, "position": float(joints[i, k])} for k, n in enumerate(robot.joint_names)]})


def link_tree(model) -> list[tuple[int, int | None]]:
    """(link frame, parent link frame) for every URDF link, the root's parent None (the world):
    the transforms then form the URDF's own tree, so a viewer can attach the robot's geometry."""
    pairs = []
    for f in range(model.nframes):
        frame = model.frames[f]
        if frame.type != pin.FrameType.BODY:
            continue
        joint_frame = model.frames[frame.parentFrame]            # the URDF joint leading to this link
        parent = joint_frame.parentFrame
        pairs.append((f, parent if model.frames[parent].type == pin.FrameType.BODY else None))
    return pairs


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return np.array([w, x, y, z])


def _scene(refs, obstacle_size) -> dict:
    depth, width, height = (float(v) for v in obstacle_size)
    cube = {"pose": pose((0.5 * depth, 0.0, 0.5 * height)), "size": vec3((depth, width, height)),
            "color": color(0.6, 0.45, 0.3, 0.8)}
    spheres = [{"pose": pose((r.x, r.y, r.z)), "size": vec3((0.03, 0.03, 0.03)), "color": color(0.9, 0.1, 0.1)}
               for r in refs.itertuples(index=False)]
    texts = [{"pose": pose((r.x, r.y, r.z + 0.04)), "billboard": True, "font_size": 12.0,
              "scale_invariant": True, "color": color(1, 1, 1), "text": f"C{r.contact_stage} {r.link}"}
             for r in refs.itertuples(index=False)]
    return {"deletions": [], "entities": [
        {"timestamp": stamp(0.0), "frame_id": S.WORLD_FRAME, "id": "robot_obstacle",
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "cubes": [cube]},
        {"timestamp": stamp(0.0), "frame_id": S.WORLD_FRAME, "id": "contact_refs",
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "spheres": spheres, "texts": texts}]}
