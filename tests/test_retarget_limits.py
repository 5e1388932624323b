"""Joint-angle decomposition, position clamping and the time-symmetric velocity limiter."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stages.retarget import rotations as rot
from stages.retarget.limits import apply_limits, rate_limit

WAIST_LAT_AXIS = np.array([0.93969262078, 0.0, 0.34202014332])


def compose(axes, angles):
    out = np.broadcast_to(np.eye(3), (len(angles), 3, 3))
    for k, axis in enumerate(axes):
        out = out @ rot.axis_angle(axis, angles[:, k])
    return out


def test_waist_decomposition_recovers_angles_within_the_joint_range():
    rng = np.random.default_rng(3)
    axes = (WAIST_LAT_AXIS, [0, 1, 0], [0, 0, 1])
    angles = rng.uniform([-0.52, -0.35, -1.39], [0.52, 0.87, 1.39], size=(2000, 3))
    first, second = rot.decompose3(compose(axes, angles), *axes)
    np.testing.assert_allclose(first, angles, atol=1e-9)
    # the other branch is a different set of angles giving the same rotation
    np.testing.assert_allclose(compose(axes, second), compose(axes, angles), atol=1e-9)
    assert np.abs(second - angles).max() > 1.0


def test_decomposition_agrees_with_scipy_davenport():
    matrices = Rotation.random(500, random_state=7).as_matrix()
    axes = np.array([WAIST_LAT_AXIS, [0, 1, 0], [0, 0, 1]])
    first, second = rot.decompose3(matrices, *axes)
    for solution in (first, second):
        np.testing.assert_allclose(compose(axes, solution), matrices, atol=1e-9)
    scipy_angles = Rotation.from_matrix(matrices).as_davenport(axes, "intrinsic")
    np.testing.assert_allclose(compose(axes, scipy_angles), matrices, atol=1e-9)


def test_gimbal_lock_keeps_the_rotation():
    # shoulder straight out to the side: ShSag and ShYaw act about the same axis
    angles = np.array([[0.3, np.pi / 2, 0.2]])
    axes = ([0, 1, 0], [1, 0, 0], [0, 0, 1])
    first, _ = rot.decompose3(compose(axes, angles), *axes)
    np.testing.assert_allclose(compose(axes, first), compose(axes, angles), atol=1e-12)


def test_branch_choice_prefers_the_solution_inside_the_limits():
    lower, upper = np.array([-3.4, -0.31, -1.57]), np.array([1.66, 2.09, 1.57])
    inside = np.array([[-2.5, 1.8, 0.4]])           # left arm raised high and out: lat beyond 90°
    axes = ([0, 1, 0], [1, 0, 0], [0, 0, 1])
    first, second = rot.decompose3(compose(axes, inside), *axes)
    assert rot.violation(first, lower, upper)[0] > 1.0          # the textbook branch is far outside
    picked = rot.decompose_within(compose(axes, inside), axes, lower, upper)
    np.testing.assert_allclose(picked, inside, atol=1e-9)


def test_clamp_reports_fraction_and_largest_violation():
    t = np.arange(5) * 0.01
    q = np.array([[0.0], [0.5], [1.2], [0.9], [0.0]])
    out, report = apply_limits(q, t, np.array([-1.0]), np.array([1.0]), np.array([1e6]))
    assert out.max() == pytest.approx(1.0)
    assert report.position_clamped[:, 0].tolist() == [False, False, True, False, False]
    assert report.max_violation[0] == pytest.approx(0.2)


def test_velocity_limit_is_respected_and_centred_on_a_step():
    dt, v = 0.01, 4.0
    t = np.arange(201) * dt
    q = np.where(t < 1.0, 0.0, 1.0)[:, None]        # a 1 rad step at t = 1 s
    out = rate_limit(q, t, np.array([v]))
    steps = np.abs(np.diff(out[:, 0])) / dt
    assert steps.max() <= v + 1e-9
    # centred: the output crosses half the step where the input steps, not a ramp time later
    crossing = t[np.argmax(out[:, 0] >= 0.5)]
    assert crossing == pytest.approx(1.0, abs=dt)
    assert out[0, 0] == 0.0 and out[-1, 0] == 1.0


def test_velocity_limit_leaves_slow_motion_untouched_and_stays_inside_limits():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.008, 0.012, 3000))
    slow = 0.5 * np.sin(2 * np.pi * 0.3 * t)[:, None]          # 0.94 rad/s peak
    fast = np.cumsum(rng.normal(0, 0.08, (3000, 4)), axis=0)   # ~8 rad/s noise
    q = np.hstack([slow, fast])
    lower, upper = np.full(5, -1.0), np.full(5, 1.0)
    out, report = apply_limits(q, t, lower, upper, np.full(5, 4.0))
    np.testing.assert_allclose(out[:, 0], slow[:, 0], atol=1e-12)
    assert not report.clamped[:, 0].any()
    assert np.all(out >= lower) and np.all(out <= upper)
    speed = np.abs(np.diff(out, axis=0)) / np.diff(t)[:, None]
    assert speed.max() <= 4.0 + 1e-9
    assert report.velocity_limited[:, 1:].mean() > 0.3
