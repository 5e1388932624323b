"""Vectorised rotation helpers for the retargeting: every function takes stacks of N rotations.

Rotation matrices are arrays of shape (N, 3, 3); quaternions are w, x, y, z.
The joint-angle decomposition (``decompose3``) works for any three axes with
the middle one perpendicular to the other two (Davenport angles), which is
what COMAN's chains need: WaistLat's axis is tilted by 20° from the
horizontal, so the waist is not a textbook Euler sequence.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions w, x, y, z (normalised here) -> (N, 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) quaternions w, x, y, z with w >= 0."""
    from scipy.spatial.transform import Rotation
    xyzw = Rotation.from_matrix(np.asarray(m).reshape(-1, 3, 3)).as_quat()
    wxyz = np.roll(xyzw, 1, axis=-1)
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(np.shape(m)[:-2] + (4,))


def axis_angle(axis, angle) -> np.ndarray:
    """Rotations about one fixed unit ``axis`` by N angles (Rodrigues) -> (N, 3, 3)."""
    x, y, z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    angle = np.atleast_1d(np.asarray(angle, dtype=float))
    s, c = np.sin(angle), np.cos(angle)
    t = 1.0 - c
    m = np.empty(angle.shape + (3, 3))
    m[..., 0, 0] = c + x * x * t
    m[..., 0, 1] = x * y * t - z * s
    m[..., 0, 2] = x * z * t + y * s
    m[..., 1, 0] = x * y * t + z * s
    m[..., 1, 1] = c + y * y * t
    m[..., 1, 2] = y * z * t - x * s
    m[..., 2, 0] = x * z * t - y * s
    m[..., 2, 1] = y * z * t + x * s
    m[..., 2, 2] = c + z * z * t
    return m


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) (or broadcastable (3,)) arrays; faster than np.cross for small rows."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate(axis, angle, v: np.ndarray) -> np.ndarray:
    """Vectors v (N, 3) rotated about one fixed unit ``axis`` by N angles (Rodrigues, no matrices)."""
    n = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    s, c = np.sin(angle)[:, None], np.cos(angle)[:, None]
    return v * c + cross(n, v) * s + np.outer(v @ n, n) * (1.0 - c)


def rotate_fixed(axis, angle, v) -> np.ndarray:
    """One fixed vector v (3,) rotated about one fixed unit ``axis`` by N angles -> (N, 3)."""
    n = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    v = np.asarray(v, dtype=float)
    along = n * (n @ v)
    return along + np.outer(np.cos(angle), v - along) + np.outer(np.sin(angle), np.cross(n, v))


def transpose(m: np.ndarray) -> np.ndarray:
    return np.swapaxes(m, -1, -2)


def signed_angle(axis: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of the rotation about ``axis`` taking the part of a perpendicular to it onto that of b."""
    a, b = np.broadcast_arrays(a, b)
    sine = cross(a, b) @ axis
    dot = np.einsum("ni,ni->n", a, b) - (a @ axis) * (b @ axis)
    return np.arctan2(sine, dot)


def decompose3(rot: np.ndarray, n1, n2, n3, *, singular_tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Both solutions (a, b, c) of R = R_n1(a) R_n2(b) R_n3(c), n2 perpendicular to n1 and n3.

    Returns two (N, 3) arrays; the first is the branch that gives (0, 0, 0)
    for R = I.  Where the decomposition is singular (n1 parallel to R n3)
    c is set to 0 and a takes the whole rotation about n1.
    """
    return decompose3_branch(rot, n1, n2, n3, 0, singular_tol), decompose3_branch(rot, n1, n2, n3, 1, singular_tol)


def decompose3_branch(rot: np.ndarray, n1, n2, n3, branch: int, singular_tol: float = 1e-6) -> np.ndarray:
    """One solution (N, 3) of R = R_n1(a) R_n2(b) R_n3(c): branch 0 gives (0, 0, 0) at R = I, branch 1 the other."""
    n1, n2, n3 = (np.asarray(n, dtype=float) / np.linalg.norm(n) for n in (n1, n2, n3))
    if abs(n1 @ n2) > 1e-9 or abs(n2 @ n3) > 1e-9:
        raise ValueError("the middle axis must be perpendicular to the other two")
    # n1 written in the plane perpendicular to n2: n1 = cos(lam) n3 + sin(lam) (n2 x n3)
    lam = np.arctan2(n1 @ np.cross(n2, n3), n1 @ n3)
    if abs(np.sin(lam)) < 1e-9:
        raise ValueError("first and last axes are parallel: a proper Euler sequence is singular at zero")
    w = rot @ n3                                   # R n3 = R_n1(a) R_n2(b) n3
    p = n1 @ rot                                   # R^T n1
    spread = np.arccos(np.clip(w @ n1, -1.0, 1.0))  # n1 . R n3 = cos(b - lam)
    sign = -np.sign(lam) if branch == 0 else np.sign(lam)
    b = lam + sign * spread
    v = rotate_fixed(n2, b, n3)                    # R_n2(b) n3, rotated onto w by R_n1(a)
    a = signed_angle(n1, v, w)
    u = rotate_fixed(n2, -b, n1)                   # R_n2(b)^T n1, reached from p by R_n3(c)
    c = signed_angle(n3, p, u)
    singular = np.abs(np.sin(spread)) < singular_tol
    if np.any(singular):
        # Gimbal lock (R n3 = ±n1): only a ± c is defined; give it all to a,
        # from R_n1(a) = R R_n2(b)^T applied to a vector perpendicular to n1.
        c = np.where(singular, 0.0, c)
        m = _any_perpendicular(n1)
        rotated = np.einsum("nij,nj->ni", rot, rotate_fixed(n2, -b, m))
        a = np.where(singular, signed_angle(n1, np.broadcast_to(m, rotated.shape), rotated), a)
    return np.stack([a, b, c], axis=1)


def decompose_within(rot: np.ndarray, axes, lower: np.ndarray, upper: np.ndarray, keep: int = 3) -> np.ndarray:
    """The first ``keep`` angles of the decomposition onto ``axes``, per frame the branch that
    violates [lower, upper] least (the second branch is computed only where the first violates)."""
    first = wrap_into(decompose3_branch(rot, *axes, 0)[:, :keep], lower, upper)
    bad = np.flatnonzero(violation(first, lower, upper) > 0.0)
    if len(bad):
        second = wrap_into(decompose3_branch(rot[bad], *axes, 1)[:, :keep], lower, upper)
        better = violation(second, lower, upper) < violation(first[bad], lower, upper) - 1e-9
        first[bad[better]] = second[better]
    return first


def _any_perpendicular(n: np.ndarray) -> np.ndarray:
    trial = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(n, trial)
    return v / np.linalg.norm(v)


def wrap_into(angle: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The representative angle + 2πk closest to the interval [lower, upper]."""
    shifted = angle - 0.5 * (lower + upper) + np.pi       # in [0, 2π) when closest to the centre
    return angle - TWO_PI * np.floor(shifted / TWO_PI)


def violation(angles: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Sum over joints of how far (rad) each angle lies outside its limits."""
    return (np.maximum(lower - angles, 0.0) + np.maximum(angles - upper, 0.0)).sum(axis=-1)
