"""Frames and clocks: Motive's up axis, the obstacle frame from the table markers,
gap filling, the Xsens-to-OptiTrack clock offset and the Xsens-world-to-obstacle
registration.

A rigid transform is a pair (R, t) with ``p_target = R @ p_source + t``.
The clock offset follows DESIGN.md: ``clock_offset_s`` is the OptiTrack
recording's start minus the Xsens recording's start, so a sample at OptiTrack
time ``tau`` happened at Xsens time ``tau + clock_offset_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from mcplan.errors import InputError, StageError

# Motive world -> Z-up, right-handed (proper rotations, so handedness is kept).
UP_AXIS_ROTATIONS = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),   # (x, y, z) -> (x, -z, y)
    "x": np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]]),    # (x, y, z) -> (y, z, x)
}


def up_axis_rotation(axis: str, *, file=None) -> np.ndarray:
    key = str(axis).strip().lower()
    if key not in UP_AXIS_ROTATIONS:
        raise InputError(f"unknown OptiTrack up axis '{axis}' (expected x, y or z)", file=file)
    return UP_AXIS_ROTATIONS[key]


def yaw_matrix(yaw_rad: float) -> np.ndarray:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_quaternions(R: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """Orientations (w,x,y,z) expressed in a frame rotated by R: q' = q_R * q.  NaN rows stay NaN."""
    out = np.full_like(quat_wxyz, np.nan)
    ok = np.all(np.isfinite(quat_wxyz), axis=1)
    if ok.any():
        q = Rotation.from_matrix(R) * Rotation.from_quat(quat_wxyz[ok][:, [1, 2, 3, 0]])
        xyzw = q.as_quat()
        wxyz = xyzw[:, [3, 0, 1, 2]]
        wxyz[wxyz[:, 0] < 0] *= -1  # one hemisphere, w >= 0, so equal rotations give equal numbers
        out[ok] = wxyz
    return out


def transform_points(R: np.ndarray, t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    return xyz @ R.T + t


# -- the obstacle frame from the table markers ---------------------------------

@dataclass
class ObstacleFrame:
    R: np.ndarray                 # OptiTrack Z-up world -> obstacle frame
    t: np.ndarray
    method: str
    residual_m: float             # RMS misfit of the table markers
    yaw_spread_deg: float = 0.0   # disagreement of the edge directions (edge method)


def obstacle_frame_from_table(table_xyz: dict[str, np.ndarray], obstacle: dict, *, file=None) -> ObstacleFrame:
    """The obstacle frame from the mean positions (Z-up OptiTrack world) of the table markers.

    scene.yaml gives ``markers`` (the corner marker first) and the corner marker's
    obstacle-frame position.  When ``marker_positions`` also gives the others'
    obstacle-frame positions, a yaw + translation fit uses them all.  Otherwise
    the convention is: the second marker lies on the top edge along the width
    (y) from the corner, the third on the top edge along the depth (x); the
    directions point into the table (from a corner at y = +width/2 towards -y).
    The table is level: z stays up.
    """
    names = list(obstacle["markers"])
    corner = np.asarray(obstacle["corner_marker_position"], dtype=float)
    known = {names[0]: corner}
    for name, pos in (obstacle.get("marker_positions") or {}).items():
        known[name] = np.asarray(pos, dtype=float)
    usable = [n for n in known if n in table_xyz]
    if len(usable) >= 3:
        src = np.array([table_xyz[n] for n in usable])
        dst = np.array([known[n] for n in usable])
        R, t = fit_yaw_translation(src, dst)
        res = float(np.sqrt(np.mean(np.sum((transform_points(R, t, src) - dst) ** 2, axis=1))))
        return ObstacleFrame(R, t, "marker_positions", res)
    if len(names) < 3:
        raise InputError("human.obstacle.markers must name three table markers (corner first)", file=file)
    depth, width, _ = (float(v) for v in obstacle["size"])
    sign_y = -1.0 if corner[1] > 0 else 1.0          # the table extends from the corner towards y = 0
    sign_x = 1.0 if corner[0] < depth / 2 else -1.0
    p0 = table_xyz[names[0]]
    yaws = []
    for name, axis_dir in ((names[1], np.array([0.0, sign_y])), (names[2], np.array([sign_x, 0.0]))):
        d = table_xyz[name][:2] - p0[:2]
        if np.hypot(*d) < 1e-3:
            raise InputError(f"table markers {names[0]} and {name} coincide", file=file)
        yaws.append(np.arctan2(axis_dir[1], axis_dir[0]) - np.arctan2(d[1], d[0]))
    mean_yaw = float(np.angle(np.mean(np.exp(1j * np.array(yaws)))))
    spread = float(np.degrees(abs(np.angle(np.exp(1j * (yaws[0] - yaws[1]))))))
    R = yaw_matrix(mean_yaw)
    t = corner - R @ p0
    heights = [abs((R @ table_xyz[n] + t)[2] - corner[2]) for n in names[1:3]]
    return ObstacleFrame(R, t, "corner_and_edges", float(np.sqrt(np.mean(np.square(heights)))), spread)


def fit_yaw_translation(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares yaw + translation mapping src points onto dst (both Z-up)."""
    a = src - src.mean(axis=0)
    b = dst - dst.mean(axis=0)
    yaw = np.arctan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    R = yaw_matrix(yaw)
    return R, dst.mean(axis=0) - R @ src.mean(axis=0)


def fit_rigid(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation + translation (Kabsch)."""
    a_mean, b_mean = src.mean(axis=0), dst.mean(axis=0)
    H = (src - a_mean).T @ (dst - b_mean)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, b_mean - R @ a_mean


# -- gaps ------------------------------------------------------------------------

def gap_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """Runs [start, stop) of invalid samples."""
    padded = np.concatenate([[True], valid, [True]]).astype(np.int8)
    change = np.diff(padded)
    return list(zip(np.flatnonzero(change == -1), np.flatnonzero(change == 1)))


def fill_gaps(xyz: np.ndarray, valid: np.ndarray, max_gap_frames: int, method: str = "cubic"):
    """Interpolate interior gaps of at most ``max_gap_frames`` samples; longer and edge gaps stay NaN.

    Returns (xyz_filled, filled_mask).
    """
    out = xyz.copy()
    filled = np.zeros(len(xyz), dtype=bool)
    idx = np.flatnonzero(valid)
    if len(idx) < 2:
        return out, filled
    targets = [np.arange(a, b) for a, b in gap_runs(valid)
               if a > 0 and b < len(valid) and (b - a) <= max_gap_frames]
    if not targets:
        return out, filled
    where = np.concatenate(targets)
    if method == "cubic" and len(idx) >= 4:
        from scipy.interpolate import CubicSpline  # imported here: scipy.interpolate costs 0.5 s to import
        out[where] = CubicSpline(idx, xyz[idx], axis=0)(where)
    elif method in ("cubic", "linear"):
        for k in range(3):
            out[where, k] = np.interp(where, idx, xyz[idx, k])
    else:
        raise StageError(f"unknown ingest.gap_fill_method '{method}' (cubic or linear)", stage="ingest")
    filled[where] = True
    return out, filled


# -- the clock offset ------------------------------------------------------------

def _bridge(times: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Linear bridging of every gap, for correlation only."""
    idx = np.flatnonzero(valid)
    out = np.empty_like(xyz)
    for k in range(3):
        out[:, k] = np.interp(times, times[idx], xyz[idx, k])
    return out


def speed_on_grid(times, xyz, valid, grid_s: float, smooth_s: float):
    """Speed (m/s) of a point on a uniform grid from its first valid time; plus the grid's validity."""
    idx = np.flatnonzero(valid)
    t0, t1 = times[idx[0]], times[idx[-1]]
    grid = t0 + np.arange(int(np.floor((t1 - t0) / grid_s)) + 1) * grid_s
    bridged = _bridge(times, xyz, valid)
    pos = np.column_stack([np.interp(grid, times, bridged[:, k]) for k in range(3)])
    window = max(1, int(round(smooth_s / grid_s)))
    if window > 1:
        kernel = np.ones(window) / window
        pos = np.column_stack([np.convolve(np.pad(pos[:, k], (window // 2, window - 1 - window // 2), mode="edge"),
                                           kernel, mode="valid") for k in range(3)])
    speed = np.linalg.norm(np.gradient(pos, grid_s, axis=0), axis=1)
    ok = np.interp(grid, times, valid.astype(float)) > 0.999  # grid points between two valid samples
    return t0, speed, ok


def _standardise(signal: np.ndarray, ok: np.ndarray) -> np.ndarray:
    out = np.zeros_like(signal)
    if ok.sum() > 2:
        values = signal[ok]
        std = values.std()
        out[ok] = (values - values.mean()) / (std if std > 1e-9 else 1.0)
    return out


def _xcorr(a: np.ndarray, b: np.ndarray, n_fft: int) -> np.ndarray:
    """corr[L] = sum_k a[k + L] b[k] for all L (negative L at the end), via FFT."""
    return np.fft.irfft(np.fft.rfft(a, n_fft) * np.conj(np.fft.rfft(b, n_fft)), n_fft)


@dataclass
class ClockEstimate:
    offset_s: float
    peak_score: float                       # mean normalised correlation at the peak (1 = identical)
    marker_segments: dict[str, list[str]]   # marker -> candidate Xsens segments, best first
    lags_s: np.ndarray = field(repr=False, default=None)
    score: np.ndarray = field(repr=False, default=None)


def estimate_clock_offset(xsens_t, segment_xyz: dict[str, np.ndarray], marker_t, markers: dict,
                          params: dict) -> list[ClockEstimate]:
    """Cross-correlate marker speeds with Xsens segment speeds over the allowed lags.

    Returns the best few peaks, best first (the registration tries them in turn).

    ``markers``: name -> (xyz (n,3), valid (n,)).  The score of a lag is the
    mean over markers of the best-matching segment's normalised correlation,
    so no marker-to-segment map is needed; the map falls out of the peak.
    """
    grid = float(params["clock_grid_s"])
    smooth = float(params["speed_smoothing_s"])
    max_lag = float(params["max_clock_offset_s"])
    min_overlap = float(params["clock_min_overlap"])
    seg_sig = {}
    all_valid = np.ones(len(xsens_t), dtype=bool)
    for name, xyz in segment_xyz.items():
        t0x, speed, ok = speed_on_grid(xsens_t, xyz, all_valid, grid, smooth)
        seg_sig[name] = (_standardise(speed, ok), ok.astype(float))
    mk_sig = {}
    for name, (xyz, valid) in markers.items():
        if valid.sum() < int(params["min_marker_samples"]):
            continue
        t0o, speed, ok = speed_on_grid(marker_t, xyz, valid, grid, smooth)
        mk_sig[name] = (t0o, _standardise(speed, ok), ok.astype(float))
    if not mk_sig:
        raise StageError("no body marker has enough valid samples to estimate the clock offset", stage="ingest")
    n_x = len(next(iter(seg_sig.values()))[0])
    n_fft = 1 << int(np.ceil(np.log2(n_x + max(len(s[1]) for s in mk_sig.values()) + 1)))
    lags = np.arange(n_fft)
    lags[lags > n_fft // 2] -= n_fft
    lag_axis = np.arange(-max_lag, max_lag + grid / 2, grid)
    total = None
    per_marker = {}
    for name, (t0o, sig, ok) in mk_sig.items():
        # lag L pairs Xsens grid sample k + L with marker sample k: offset = t0x - t0o + L * grid
        offsets = t0x - t0o + lags * grid
        best = None
        scores = {}
        for seg, (ssig, sok) in seg_sig.items():
            overlap = _xcorr(sok, ok, n_fft)
            corr = _xcorr(ssig, sig, n_fft) / np.maximum(overlap, 1.0)
            corr[overlap < min_overlap * ok.sum()] = 0.0   # too little overlap to mean anything
            scores[seg] = corr
            best = corr if best is None else np.maximum(best, corr)
        per_marker[name] = (offsets, scores)
        order = np.argsort(offsets)
        aligned = np.interp(lag_axis, offsets[order], best[order])
        total = aligned if total is None else total + aligned
    total /= len(mk_sig)
    estimates = []
    separation = max(1, int(round(float(params["clock_peak_separation_s"]) / grid)))
    for k in _peaks(total, int(params["clock_candidates"]), separation):
        offset = lag_axis[k]
        if 0 < k < len(total) - 1:  # parabolic refinement of the peak
            y0, y1, y2 = total[k - 1], total[k], total[k + 1]
            denom = y0 - 2 * y1 + y2
            if denom < 0:
                offset += 0.5 * (y0 - y2) / denom * grid
        candidates = {}
        for name, (offsets, scores) in per_marker.items():
            order = np.argsort(offsets)
            at = {seg: float(np.interp(offset, offsets[order], corr[order])) for seg, corr in scores.items()}
            candidates[name] = sorted(at, key=at.get, reverse=True)
        estimates.append(ClockEstimate(float(offset), float(total[k]), candidates, lag_axis, total))
    return estimates


def _peaks(score: np.ndarray, count: int, separation: int) -> list[int]:
    """Indices of the ``count`` highest local maxima at least ``separation`` samples apart."""
    order = np.argsort(score)[::-1]
    chosen: list[int] = []
    for k in order:
        if all(abs(int(k) - c) >= separation for c in chosen):
            chosen.append(int(k))
            if len(chosen) == count:
                break
    return chosen


# -- registration: Xsens world -> obstacle ----------------------------------------

@dataclass
class Registration:
    R: np.ndarray
    t: np.ndarray
    clock_offset_s: float
    rms_m: float
    marker_rms_m: dict[str, float]
    marker_segments: dict[str, str]
    marker_offsets: dict[str, list[float]]    # marker position in its segment's frame, m
    samples: int
    correlation_offset_s: float = 0.0         # the clock offset the speed correlation gave, before refinement
    correlation_peak: float = 0.0


class _Track:
    """Xsens segment positions and rotation matrices, linearly interpolated at any Xsens time."""

    def __init__(self, times, xyz, rotm):
        self.times, self.xyz, self.rotm = times, xyz, rotm

    def at(self, t):
        i = np.clip(np.searchsorted(self.times, t) - 1, 0, len(self.times) - 2)
        w = np.clip((t - self.times[i]) / (self.times[i + 1] - self.times[i]), 0.0, 1.0)
        return ((1 - w)[:, None] * self.xyz[i] + w[:, None] * self.xyz[i + 1],
                (1 - w)[:, None, None] * self.rotm[i] + w[:, None, None] * self.rotm[i + 1])


def _rotation_from(params: np.ndarray, dof: int) -> np.ndarray:
    if dof == 4:
        return yaw_matrix(params[0])
    return Rotation.from_rotvec(params[:3]).as_matrix()


def register_xsens(xsens_t, segment_xyz, segment_quat, marker_t, markers, clock: ClockEstimate,
                   R0: np.ndarray, t0: np.ndarray, params: dict, *, refine_clock: bool = True) -> Registration:
    """Fit the Xsens-world-to-obstacle transform, each marker's offset on its segment and the clock offset.

    The model: marker(tau) = R (p_s(tau + c) + R_s(tau + c) o_m) + t, with
    p_s, R_s the pose of the marker's segment in the Xsens world, o_m the
    marker's fixed position on it and c the clock offset.  A robust loss keeps
    a few stray samples from pulling the fit.
    """
    from scipy.optimize import least_squares

    dof = int(params["registration_dof"])
    if dof not in (4, 6):
        raise StageError(f"ingest.registration_dof must be 4 or 6, got {dof}", stage="ingest")
    rng = np.random.default_rng(0)
    max_samples = int(params["registration_samples"])
    tracks = {seg: _Track(xsens_t, segment_xyz[seg],
                          Rotation.from_quat(segment_quat[seg][:, [1, 2, 3, 0]]).as_matrix())
              for seg in segment_xyz}
    # samples this close to either end of the Xsens recording may leave it while the clock offset is refined
    margin = float(params["registration_edge_margin_s"])
    samples = {}
    for name, (xyz, valid) in markers.items():
        tx = marker_t + clock.offset_s
        ok = valid & (tx > xsens_t[0] + margin) & (tx < xsens_t[-1] - margin)
        idx = np.flatnonzero(ok)
        if len(idx) < int(params["min_marker_samples"]):
            continue
        if len(idx) > max_samples:
            idx = np.sort(rng.choice(idx, max_samples, replace=False))
        samples[name] = (marker_t[idx], xyz[idx])
    if len(samples) < 2:
        raise StageError("fewer than two body markers overlap the Xsens recording; cannot register", stage="ingest")

    def offset_for(seg, c, R, t, tau, obs):
        p, Rs = tracks[seg].at(tau + c)
        y = (obs - t) @ R - p                       # R^T (obs - t) - p, per sample
        o = np.einsum("nji,nj->i", Rs, y) / len(y)  # mean of R_s^T y
        res = y - np.einsum("nij,j->ni", Rs, o)
        return o, float(np.sqrt(np.mean(np.sum(res ** 2, axis=1))))

    def fit_transform(assign, offsets, c):
        src, dst = [], []
        for name, seg in assign.items():
            tau, obs = samples[name]
            p, Rs = tracks[seg].at(tau + c)
            src.append(p + np.einsum("nij,j->ni", Rs, offsets[name]))
            dst.append(obs)
        src, dst = np.concatenate(src), np.concatenate(dst)
        return fit_yaw_translation(src, dst) if dof == 4 else fit_rigid(src, dst)

    c = clock.offset_s
    R, t = R0, t0
    # start from the best-correlating segment of each marker, then let the geometry decide: the marker
    # rides rigidly on its segment, so the right segment is the one a fixed offset fits best
    assign = {name: clock.marker_segments[name][0] for name in samples}
    offsets = {name: np.zeros(3) for name in samples}
    for _ in range(int(params["registration_rounds"])):
        for _ in range(int(params["registration_alternations"])):  # offsets given the transform, and back
            offsets = {name: offset_for(seg, c, R, t, *samples[name])[0] for name, seg in assign.items()}
            R, t = fit_transform(assign, offsets, c)
        for name in samples:
            fits = {seg: offset_for(seg, c, R, t, *samples[name]) for seg in tracks}
            assign[name] = min(fits, key=lambda s: fits[s][1])
            offsets[name] = fits[assign[name]][0]

    names = sorted(samples)
    f_scale = float(params["registration_loss_scale_m"])

    def unpack(x):
        k = 0
        cc = c
        if refine_clock:
            cc = x[0]
            k = 1
        n_rot = 1 if dof == 4 else 3
        RR = _rotation_from(x[k:k + n_rot], dof)
        tt = x[k + n_rot:k + n_rot + 3]
        oo = x[k + n_rot + 3:].reshape(-1, 3)
        return cc, RR, tt, oo

    def residuals(x):
        cc, RR, tt, oo = unpack(x)
        out = []
        for name, o in zip(names, oo):
            tau, obs = samples[name]
            p, Rs = tracks[assign[name]].at(tau + cc)
            pred = (p + np.einsum("nij,j->ni", Rs, o)) @ RR.T + tt
            out.append((pred - obs).ravel())
        return np.concatenate(out)

    rot0 = [np.arctan2(R[1, 0], R[0, 0])] if dof == 4 else list(Rotation.from_matrix(R).as_rotvec())
    x0 = np.concatenate([[c] if refine_clock else [], rot0, t, np.concatenate([offsets[n] for n in names])])
    # lsmr, not the dense SVD: a tall SVD under a busy multithreaded BLAS can take half a second per step
    fit = least_squares(residuals, x0, loss="soft_l1", f_scale=f_scale, x_scale="jac",
                        max_nfev=int(params["registration_max_evaluations"]),
                        tr_solver="lsmr")
    c, R, t, oo = unpack(fit.x)
    res = residuals(fit.x).reshape(-1, 3)
    per = {}
    start = 0
    for name in names:
        n = len(samples[name][0])
        per[name] = float(np.sqrt(np.mean(np.sum(res[start:start + n] ** 2, axis=1))))
        start += n
    return Registration(R=R, t=t, clock_offset_s=float(c),
                        rms_m=float(np.sqrt(np.mean(np.sum(res ** 2, axis=1)))), marker_rms_m=per,
                        marker_segments={n: assign[n] for n in names},
                        marker_offsets={n: [float(v) for v in o] for n, o in zip(names, oo)},
                        samples=int(len(res)))
