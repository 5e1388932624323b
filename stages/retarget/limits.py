"""Keep retargeted joint trajectories inside COMAN's position and velocity limits.

Position: a plain clamp, with the largest violation before it reported.
Velocity: a time-symmetric rate limiter.  A causal rate limiter (each sample
at most v·dt from the previous output) lags behind fast motion; run backwards
it leads.  Their mean is centred — a step becomes a ramp centred on the step,
so timing is not shifted — and it still respects the limit (the mean of two
signals whose steps are ≤ v·dt has steps ≤ v·dt) and the position limits (the
mean of two values inside an interval is inside it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class LimitReport:
    """Per joint (arrays in joint order): what the limits changed."""
    position_clamped: np.ndarray      # (N, J) bool: moved to respect the position limits (clamped or refitted)
    velocity_limited: np.ndarray      # (N, J) bool: the rate limiter moved the sample
    max_violation: np.ndarray         # (J,) largest distance outside the position limits before clamping (rad)
    max_speed_before: np.ndarray      # (J,) largest |dq/dt| after the clamp, before the rate limiter (rad/s)

    @property
    def clamped(self) -> np.ndarray:
        """(N, J) bool: the output differs from the mapped angle."""
        return self.position_clamped | self.velocity_limited


def clamp_positions(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clamped q, (N, J) clamped mask, (J,) largest violation in rad)."""
    below = lower - q
    above = q - upper
    violation = np.maximum(np.maximum(below, above), 0.0)
    return np.clip(q, lower, upper), violation > 0.0, violation.max(axis=0, initial=0.0)


def _rate_limit_forward(q: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Causal rate limiter along axis 0.  Loops only where a step exceeds the limit."""
    out = q.copy()
    jumps = np.abs(np.diff(q, axis=0)) > step[1:] if q.shape[0] > 1 else np.zeros((0,) + q.shape[1:], bool)
    for j in np.flatnonzero(jumps.any(axis=0)):
        column, limit = out[:, j], step[:, j]
        source = q[:, j]
        i = int(np.flatnonzero(jumps[:, j])[0]) + 1
        n = len(column)
        while i < n:
            delta = source[i] - column[i - 1]
            if abs(delta) <= limit[i]:
                # caught up: jump to the next frame whose raw step is too large
                column[i] = source[i]
                later = np.flatnonzero(jumps[i:, j])
                if not len(later):
                    break
                nxt = i + int(later[0]) + 1
                column[i:nxt] = source[i:nxt]
                i = nxt
                continue
            column[i] = column[i - 1] + np.sign(delta) * limit[i]
            i += 1
    return out


def rate_limit(q: np.ndarray, time_s: np.ndarray, max_speed: np.ndarray) -> np.ndarray:
    """Time-symmetric velocity limiting of (N, J) samples at times ``time_s`` to ``max_speed`` (rad/s)."""
    if len(q) < 2:
        return q.copy()
    dt = np.diff(time_s)
    step = np.empty_like(q)
    step[0] = np.inf
    step[1:] = dt[:, None] * max_speed[None, :]
    forward = _rate_limit_forward(q, step)
    # backwards: the step between samples i and i+1 is bounded by the same dt
    step_back = np.empty_like(q)
    step_back[0] = np.inf
    step_back[1:] = step[1:][::-1]
    backward = _rate_limit_forward(q[::-1], step_back)[::-1]
    return 0.5 * (forward + backward)


def apply_limits(q: np.ndarray, time_s: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 max_speed: np.ndarray, within: np.ndarray | None = None,
                 tolerance: float = 1e-12) -> tuple[np.ndarray, LimitReport]:
    """Clamp to the position limits, then velocity-limit; report per sample and joint what changed.

    ``q`` is the exact map; ``within`` (optional) its own version inside the
    position limits (the joint map refits limbs rather than clamping each
    angle) and replaces the plain clamp.  Violations are measured on ``q``.
    """
    clamped, position_mask, max_violation = clamp_positions(q, lower, upper)
    if within is not None:
        clamped = np.clip(within, lower, upper)
        position_mask = np.abs(clamped - q) > tolerance
    speed = np.abs(np.diff(clamped, axis=0)) / np.diff(time_s)[:, None] if len(q) > 1 else np.zeros((0, q.shape[1]))
    limited = rate_limit(clamped, time_s, max_speed)
    limited = np.clip(limited, lower, upper)          # rounding only
    velocity_mask = np.abs(limited - clamped) > tolerance
    report = LimitReport(position_clamped=position_mask, velocity_limited=velocity_mask,
                         max_violation=max_violation, max_speed_before=speed.max(axis=0, initial=0.0))
    return limited, report
