"""The climb as a motion: keyframe postures by IK, then the whole trajectory on a fine time grid.

Between keyframes the posture reference follows a minimum-jerk blend in joint
space, while the IK keeps every contact fixed and drives each moving link
along its path.  A path ends (touchdown) or starts (release) with a straight
segment along the surface normal at a constant speed, so contacts are made and
broken with a non-zero normal speed rather than approached asymptotically.
A slow postural sway of a few millimetres rides on the pelvis reference
throughout, so that no stage is a frozen skeleton (contacts stay put).
The true motion at any instant is the linear interpolation (in joint space)
of the grid; every output file samples that same function.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from mcplan.errors import StageError
from mcplan.synth.choreography import Keyframe, Phase
from mcplan.synth.ik import BodyIK, PointTask, RotationTask
from mcplan.synth.skeleton import Skeleton


def relaxed_posture(sk: Skeleton) -> np.ndarray:
    """Standing, arms hanging at the sides with slightly bent elbows and knees (the posture prior)."""
    q = sk.neutral()
    angles = {  # joint -> Euler angles (deg) in the joint's axis order
        "jRightShoulder": (82, 0, 0), "jLeftShoulder": (-82, 0, 0),
        "jRightElbow": (15, 0, 0), "jLeftElbow": (-15, 0, 0),
        "jRightKnee": (5, 0, 0), "jLeftKnee": (5, 0, 0),
        "jRightHip": (-4, 0, 0), "jLeftHip": (-4, 0, 0),
    }
    for joint, deg in angles.items():
        i = sk.q_index(joint)
        q[i:i + 3] = np.deg2rad(deg)
    return q


# joints a person hardly moves in these postures are held closer to the prior
STIFF_JOINTS = ("jRightT4Shoulder", "jLeftT4Shoulder", "jT1C7", "jC1Head")


def posture_weights(sk: Skeleton, weight: float, stiff_factor: float, base_weight: float = 0.0) -> np.ndarray:
    """Posture-task weight per velocity coordinate; ``base_weight`` on the pelvis pose."""
    w = np.full(sk.model.nv, weight)
    w[:6] = base_weight
    for joint in STIFF_JOINTS:
        i = sk.v_index(joint)
        w[i:i + 3] *= stiff_factor
    for joint in ("jL5S1", "jL4L3", "jL1T12", "jT9T8"):   # spread trunk flexion over the spine
        i = sk.v_index(joint)
        w[i:i + 3] *= stiff_factor / 2
    for joint in ("jRightElbow", "jLeftElbow", "jRightWrist", "jLeftWrist"):
        i = sk.v_index(joint) + 2          # elbow ab/adduction, wrist twist
        w[i] *= stiff_factor
    return w


class MotionBuilder:
    def __init__(self, sk: Skeleton, scene, params: dict, speed_scale: float = 1.0):
        """``speed_scale``: how much faster than nominal the climb runs (a short --duration)."""
        self.sk = sk
        self.scene = scene
        self.p = params
        self.ik = BodyIK(sk, scene, params)
        self.w_post = posture_weights(sk, params["posture_weight"], params["posture_stiff_factor"])
        # between keyframes the pelvis also follows the blended keyframe pelvis (no hip hiking)
        dt = 1.0 / params["motion_rate_hz"]
        speed = np.full(sk.model.nv, params["max_joint_speed_radps"])
        speed[:3] = params["max_pelvis_speed_mps"]
        speed[3:6] = params["max_pelvis_turn_radps"]
        self.max_change = speed * max(1.0, speed_scale) * dt   # per grid step: no jumps between IK solutions
        self.w_traj = posture_weights(sk, params["posture_weight"], params["posture_stiff_factor"],
                                      params["trajectory_pelvis_weight"]) * params["trajectory_posture_gain"]

    # -- keyframes ----------------------------------------------------------
    def contact_tasks(self, contacts: dict, weight=0.0) -> tuple[list, list]:
        points, rotations = [], []
        for link, (_, target) in contacts.items():
            seg, local = self.sk.contact_points[link]
            points.append(PointTask(seg, local, np.asarray(target, float), weight))
            if link.endswith("Foot"):   # a foot is a 6D contact: sole flat, heading fixed
                rotations.append(RotationTask(seg, np.eye(3), weight))
        return points, rotations

    def clear_points(self, contacts, exempt=()):
        """The contact point and the other skin points of every link not in contact (and not landing)."""
        return [point for l in self.sk.contact_points if l not in contacts and l not in exempt
                for point in [self.sk.contact_points[l], *self.sk.skin_points.get(l, ())]]

    def solve_keyframe(self, key: Keyframe, q_start: np.ndarray, q_prior: np.ndarray) -> np.ndarray:
        points, rotations = self.contact_tasks(key.contacts)
        wk = self.p["keyframe_weights"]
        points.append(PointTask("Pelvis", np.zeros(3), key.pelvis, wk["pelvis"]))
        rotations.append(RotationTask("Pelvis", Rotation.from_euler("y", key.pelvis_pitch_deg, degrees=True)
                                      .as_matrix(), wk["pelvis_rotation"]))
        rotations.append(RotationTask("T8", Rotation.from_euler("y", key.chest_pitch_deg, degrees=True)
                                      .as_matrix(), wk["chest_rotation"]))
        for seg, (R, w) in key.segment_rotations.items():   # yaw left free: palms flat, shins level
            rotations.append(RotationTask(seg, R, w, free_axis=np.array([0.0, 0.0, 1.0])))
        for link, target in key.free_points.items():
            seg, local = self.sk.contact_points[link]
            points.append(PointTask(seg, local, target, wk["free_point"]))
        q, err = self.ik.solve(q_start, points, rotations, q_prior, self.w_post,
                               self.clear_points(key.contacts), iterations=self.p["keyframe_iterations"])
        if err > self.p["contact_tolerance_m"]:
            raise StageError(f"keyframe {key.name}: contacts unreachable (error {err * 1000:.1f} mm)",
                             stage="synth")
        return q

    # -- the whole climb ----------------------------------------------------
    def solve_keyframes(self, keys: dict, order) -> dict:
        prior = relaxed_posture(self.sk)
        q = prior.copy()
        q[0], q[1] = keys[order[0]].pelvis[:2]
        out = {}
        for name in order:
            q = self.solve_keyframe(keys[name], q, prior)
            out[name] = q
        return out

    def trajectory(self, keys: dict, q_keys: dict, phases: list[Phase], contacts_at) -> tuple:
        """IK on a uniform grid over all phases: (times (N,), configurations (N, nq))."""
        dt = 1.0 / self.p["motion_rate_hz"]
        t_end = phases[-1].t1
        times = np.arange(int(np.floor(t_end / dt + 1e-9)) + 1) * dt
        q = q_keys[phases[0].start_key].copy()
        Q = np.empty((len(times), self.sk.model.nq))
        paths = {}
        phase_index = 0
        for i, t in enumerate(times):
            while phase_index < len(phases) - 1 and t >= phases[phase_index].t1 - 1e-9:
                phase_index += 1
            ph = phases[phase_index]
            if id(ph) not in paths:
                paths[id(ph)] = self._paths_for(ph, keys, q)
            q = self._step(q, t, ph, keys, q_keys, paths[id(ph)], contacts_at(t))
            Q[i] = q
        return times, Q

    def _paths_for(self, ph: Phase, keys: dict, q_now) -> dict:
        """The moving links' paths during a phase, as functions of time."""
        self.ik.update(q_now)
        p = self.p
        paths = {}
        if ph.added:
            seg, local = self.sk.contact_points[ph.added]
            start = self.ik.point_world(seg, local)
            _, target = keys[ph.end_key].contacts[ph.added]
            paths[ph.added] = _touchdown_path(start, np.asarray(target, float), np.array([0.0, 0.0, 1.0]),
                                              ph.t0, ph.t1, p["touchdown_speed_mps"], p["approach_s"],
                                              p["path_clearance_m"])
        if ph.released:
            seg, local = self.sk.contact_points[ph.released]
            start = self.ik.point_world(seg, local)
            # a hurried swing lifts the foot off briefly: its leg is needed for the knee
            paths[ph.released] = _liftoff_path(start, np.array([0.0, 0.0, 1.0]), ph.t0,
                                               p["liftoff_speed_mps"], p["approach_s"] / ph.hurry)
        return paths

    def _step(self, q, t, ph: Phase, keys, q_keys, paths, contacts) -> np.ndarray:
        tau = 0.0 if ph.t1 <= ph.t0 else np.clip((t - ph.t0) / (ph.t1 - ph.t0), 0.0, 1.0)
        blend = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)     # minimum jerk
        q_ref = pin.interpolate(self.sk.model, q_keys[ph.start_key], q_keys[ph.end_key], blend)
        q_ref[:3] += self._sway(t)
        targets = {l: keys[ph.end_key].contacts.get(l, keys[ph.start_key].contacts.get(l)) for l in contacts}
        points, rotations = self.contact_tasks(targets)
        moving = []
        for link, path in paths.items():
            target, scale = path(t)
            if target is None or link in contacts:
                continue
            seg, local = self.sk.contact_points[link]
            points.append(PointTask(seg, local, target, self.p["path_weight"] * scale))
            if self.scene.distance(target[None])[0][0] < self.p["clearance_m"]:
                moving.append(link)   # only its last approach / first lift may come closer
        for seg, (R, w) in keys[ph.end_key].segment_rotations.items():
            if w * blend > 0:   # (a zero weight would make it a hard task)
                rotations.append(RotationTask(seg, R, w * blend, free_axis=np.array([0.0, 0.0, 1.0])))
        exempt = set(moving)
        q, err = self.ik.solve(q, points, rotations, q_ref, self.w_traj,
                               self.clear_points(contacts, exempt), iterations=self.p["ik_iterations"],
                               max_change=self.max_change * ph.hurry)
        if err > self.p["contact_tolerance_m"]:
            raise StageError(f"t = {t:.2f} s: contacts drift by {err * 1000:.1f} mm", stage="synth")
        return q


    def _sway(self, t: float) -> np.ndarray:
        """A slow postural sway of the pelvis (nobody holds perfectly still); contacts stay put."""
        a = self.p["sway_amplitude_m"]
        f = self.p["sway_frequency_hz"]
        return a * np.array([np.sin(2 * np.pi * f * t), 0.6 * np.sin(2 * np.pi * 0.73 * f * t + 1.0),
                             0.3 * np.sin(2 * np.pi * 1.37 * f * t + 2.0)])


def _touchdown_path(start, target, normal, t0, t1, speed, approach_s, clearance):
    """Rise clear of the surface, then come down along the normal at a constant speed."""
    approach_s = min(approach_s, 0.4 * (t1 - t0))
    t_app = t1 - approach_s
    p_app = target + normal * speed * approach_s
    mid = 0.5 * (start + p_app)
    mid[2] = max(mid[2], p_app[2] + clearance)
    knots = np.array([t0, 0.5 * (t0 + t_app), t_app])
    spline = CubicSpline(knots, np.vstack([start, mid, p_app]), axis=0,
                         bc_type=((1, np.zeros(3)), (1, -normal * speed)))

    def path(t):
        if t < t0 or t > t1:
            return None, 0.0
        if t <= t_app:
            return spline(t), 1.0
        return target + normal * speed * (t1 - t), 1.0
    return path


def _liftoff_path(start, normal, t0, speed, approach_s):
    """Leave the surface along its normal at a constant speed, then slow down while the
    path hands the link over to the posture (its weight fades out, so nothing snaps)."""
    def path(t):
        tau = t - t0
        if tau < 0 or tau > 2 * approach_s:
            return None, 0.0
        if tau <= approach_s:
            return start + normal * speed * tau, 1.0
        fade = (tau - approach_s) / approach_s          # 0 -> 1
        rise = speed * approach_s * (1.0 + fade - 0.5 * fade ** 2)
        return start + normal * rise, 1.0 - fade
    return path
