"""Time parameterisation: a phase's configuration path, played with a quintic (minimum-jerk) time scaling.

The nodes of a phase are joined by a C2 cubic spline in a vector form of the
configuration, x = (base position, base rotation vector relative to the
phase's first orientation, joints), parameterised by chord length u in
[0, 1].  The phase is played as u = s(t / T) with the minimum-jerk profile
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, whose speed and acceleration vanish
at both ends, so phases join with continuous velocity and acceleration.
Since max ds/dtau = 15/8, choosing

    T = 15/8 * max_j max_u |dx_j/du| / cap_j

keeps every coordinate within its speed cap (joints: joint_speed_cap_rps,
base: base_speed_cap_mps and base_rotation_cap_rps); T is lengthened where the
path bends so that joint accelerations stay below joint_acceleration_cap_rps2
(bound below), and so that the horizontal centre of mass accelerates by at most
com_acceleration_cap_mps2 (the CoM at the nodes splined alike, its acceleration under the profile
evaluated exactly).
T is rounded up to whole samples and to at least min_phase_s: durations follow from the path.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from models.layout import BASE_NQ, BASE_NV

PEAK_SPEED = 15.0 / 8.0              # max ds/dtau of the minimum-jerk profile
PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)  # max |d2s/dtau2|


def min_jerk(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)


def to_vector(q_list: list[np.ndarray], reference_rotation: np.ndarray) -> np.ndarray:
    """(n, nv): base position, rotation vector of R_ref^T R, joints."""
    out = np.empty((len(q_list), len(q_list[0]) - BASE_NQ + BASE_NV))
    for k, q in enumerate(q_list):
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        out[k, :3] = q[:3]
        out[k, 3:6] = pin.log3(reference_rotation.T @ rotation)
        out[k, BASE_NV:] = q[BASE_NQ:]
    return out


def to_configurations(x: np.ndarray, reference_rotation: np.ndarray) -> np.ndarray:
    out = np.empty((len(x), x.shape[1] - BASE_NV + BASE_NQ))
    for k, row in enumerate(x):
        quat = pin.Quaternion(reference_rotation @ pin.exp3(row[3:6]))
        quat.normalize()
        out[k, :3] = row[:3]
        out[k, 3:7] = quat.coeffs()  # x, y, z, w as Pinocchio stores them
        out[k, BASE_NQ:] = row[BASE_NV:]
    return out


def caps(params: dict, joints: int) -> np.ndarray:
    return np.concatenate([np.full(3, float(params["base_speed_cap_mps"])),
                           np.full(3, float(params["base_rotation_cap_rps"])),
                           np.full(joints, float(params["joint_speed_cap_rps"]))])


def thin(x: np.ndarray, cap: np.ndarray, spacing: float) -> list[int]:
    """Indices of nodes at least ``spacing`` apart (in seconds at the speed caps), first and last kept: nodes
    crowded where the IK converges would make the spline through them bend sharply."""
    kept = [0]
    for k in range(1, len(x) - 1):
        if np.max(np.abs(x[k] - x[kept[-1]]) / cap) >= spacing:
            kept.append(k)
    last = len(x) - 1
    if last > 0:
        if len(kept) > 1 and np.max(np.abs(x[last] - x[kept[-1]]) / cap) < spacing / 2:
            kept[-1] = last   # the end node replaces a node crowding it
        else:
            kept.append(last)
    return kept


def path_function(u: np.ndarray, x: np.ndarray):
    """The path through the nodes (u, x): a natural cubic spline, a straight line for two nodes, as
    ``path(s, derivative=0)`` evaluated at the parameters s (an array)."""
    if len(x) > 2:
        spline = CubicSpline(u, x, bc_type="natural")
        return lambda s, derivative=0: spline(s, derivative)

    def line(s, derivative=0):
        s = np.asarray(s, float)
        if derivative == 0:
            return x[0] + np.outer(s, x[1] - x[0])
        return np.broadcast_to(x[1] - x[0] if derivative == 1 else np.zeros(x.shape[1]), (len(s), x.shape[1]))
    return line


def com_duration(u: np.ndarray, com: np.ndarray, cap: float) -> float:
    """The shortest T at which the horizontal CoM, splined over u and played as u = s(t / T), accelerates by
    at most ``cap``: |c''(s) s'^2 + c'(s) s''| / T^2 with s' and s'' the profile's derivatives in tau."""
    tau = np.linspace(0.0, 1.0, 2001)
    s = min_jerk(tau)
    speed = 30.0 * tau ** 2 * (1.0 - tau) ** 2
    turn = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    path = path_function(u, com)
    peak = np.linalg.norm(path(s, 2) * speed[:, None] ** 2 + path(s, 1) * turn[:, None], axis=1).max()
    return float(np.sqrt(peak / cap))


def time_phase(nodes: list[np.ndarray], params: dict, lower=None, upper=None,
               com_of=None) -> np.ndarray | None:
    """Samples (n, nq) of one phase at the stage's rate, without its first instant (the previous sample).

    ``com_of``: configurations (n, nq) -> their horizontal centre of mass (n, 2); the CoM's acceleration
    along the path is kept below com_acceleration_cap_mps2, so that the centre of pressure stays within
    (CoM height / g) x cap of the CoM (the quasi-static assumption: a fast shift towards a support edge
    tips the robot over): bounded from the node CoMs splined like the path, then checked on the samples
    (up to COM_RETIMINGS longer durations).
    None when the phase does not move.
    """
    reference = pin.Quaternion(nodes[0][6], nodes[0][3], nodes[0][4], nodes[0][5]).toRotationMatrix()
    x = to_vector(nodes, reference)
    cap = caps(params, x.shape[1] - BASE_NV)
    kept = thin(x, cap, float(params["node_spacing_s"]))
    x = x[kept]
    chord = np.r_[0.0, np.cumsum(np.max(np.abs(np.diff(x, axis=0)) / cap, axis=1))]
    if len(x) < 2 or chord[-1] < 1e-9:
        return None
    u = chord / chord[-1]
    fine = np.linspace(0.0, 1.0, 2001)
    path = path_function(u, x)
    slope, bend = np.abs(path(fine, 1)).max(axis=0), np.abs(path(fine, 2)).max(axis=0)
    # |d2x/dt2| <= |x''| (s')^2 + |x'| |s''| <= (|x''| PEAK_SPEED^2 + |x'| PEAK_ACCELERATION) / T^2
    acceleration_cap = float(params["joint_acceleration_cap_rps2"])
    by_acceleration = np.sqrt(np.max((bend[BASE_NV:] * PEAK_SPEED ** 2 + slope[BASE_NV:] * PEAK_ACCELERATION) / acceleration_cap))
    com_cap = float(params["com_acceleration_cap_mps2"])
    node_com = None if com_of is None else com_of(to_configurations(x, reference))
    by_com = 0.0 if node_com is None else com_duration(u, node_com, com_cap)
    duration = max(PEAK_SPEED * float(np.max(slope / cap)), float(by_acceleration), float(by_com),
                   float(params["min_phase_s"]))
    rate = float(params["rate_hz"])
    for _ in range(COM_RETIMINGS + 1):
        n = int(np.ceil(duration * rate - 1e-9))
        values = np.array(path(min_jerk(np.arange(1, n + 1) / n)))
        values[-1] = x[-1]
        q = to_configurations(values, reference)
        if lower is not None:
            q[:, BASE_NQ:] = np.clip(q[:, BASE_NQ:], lower[BASE_NQ:], upper[BASE_NQ:])
        if com_of is None:
            return q
        # the node CoMs' spline misses a sharp turn of the path between nodes (a joint reaching its limit
        # margin): check the samples themselves, and slow the phase down where they exceed the cap
        peak = sampled_com_acceleration(com_of(q), node_com[0], rate)
        if peak <= com_cap:
            return q
        duration *= 1.01 * np.sqrt(peak / com_cap)
    return q


COM_RETIMINGS = 3  # most re-timings of one phase for its sampled CoM acceleration


def sampled_com_acceleration(com: np.ndarray, start: np.ndarray, rate: float) -> float:
    """Largest horizontal CoM acceleration (m/s^2) by second differences of the samples ``com`` (n, 2)
    played after the phase's start ``start`` (2,), at rest before and after."""
    track = np.vstack([start, start, com, com[-1:]])
    return float(np.linalg.norm(np.diff(track, 2, axis=0), axis=1).max() * rate ** 2)
