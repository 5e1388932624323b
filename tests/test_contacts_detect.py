"""Contact detection on synthetic trajectories: geometry, speed, hysteresis, gaps, minimum duration."""

import numpy as np
import pytest

from mcplan.config import load_config
from schemas.contacts import SURFACES
from stages.contacts.detect import (detect_link, drop_short_runs, hysteresis, moving_average, runs,
                                    settle_runs, surface_distance)

PARAMS = load_config()["contacts"]
BOX = (0.8, 3.8, 0.65)   # depth, width, height (m)
RATE = 100.0


def surface_names(index):
    return [SURFACES[i] if i >= 0 else None for i in index]


def test_distances_to_floor_and_box_faces():
    points = np.array([
        [-0.50, 0.0, 0.02],    # 2 cm above the floor in front of the table
        [0.40, 0.5, 0.67],     # 2 cm above the top
        [-0.03, 0.0, 0.40],    # 3 cm in front of the near face
        [0.40, 0.0, 0.64],     # 1 cm inside, under the top
        [-0.20, 0.0, 0.60],    # 20 cm in front of the near face, 5 cm below the top edge
        [0.40, 1.95, 0.30],    # 5 cm beyond the left face
        [np.nan, 0.0, 0.0],
    ])
    d, s = surface_distance(points, BOX)
    assert surface_names(s) == ["floor", "obstacle_top", "obstacle_front", "obstacle_top", "obstacle_front", "obstacle_left", None]
    np.testing.assert_allclose(d[:6], [0.02, 0.02, 0.03, -0.01, 0.20, 0.05], atol=1e-12)
    assert np.isnan(d[6])


def test_moving_average_skips_nan_and_keeps_gaps_missing():
    x = np.array([1.0, 2.0, np.nan, 4.0, 5.0])
    out = moving_average(x, 3)
    np.testing.assert_allclose(out[[0, 1, 3, 4]], [1.5, 1.5, 4.5, 4.5])
    assert np.isnan(out[2])


def test_hysteresis_holds_between_thresholds_and_through_missing_samples():
    enter, leave = PARAMS["enter_distance_m"], PARAMS["exit_distance_m"]
    between = (enter + leave) / 2
    d = np.array([leave + 0.06, enter / 2, between, np.nan, between, leave + 0.01, between, enter / 2])
    v = np.zeros_like(d)
    state = hysteresis(d, v, PARAMS)
    # enters below the entry gate; between the gates and the missing sample hold; above the exit gate leaves;
    # between the gates does not re-enter; below the entry gate does
    assert state.tolist() == [False, True, True, True, True, False, False, True]


def test_fast_point_close_to_surface_is_not_a_contact():
    d = np.full(5, 0.005)
    assert not hysteresis(d, np.full(5, 1.0), PARAMS).any()


def test_short_runs_are_removed_but_recording_edges_kept():
    t = np.arange(20) / RATE
    state = np.zeros(20, bool)
    state[:3] = True          # edge run: kept although short
    state[8:11] = True        # 30 ms blip inside: removed
    out = drop_short_runs(t, state, True, 0.15)
    assert out[:3].all() and not out[8:11].any()


def min_jerk(t, t0, t1, a, b):
    s = np.clip((t - t0) / (t1 - t0), 0, 1)
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def hand_on_top(noise_m=0.002, gap=None, standoff=0.0, seed=0):
    """A hand comes down onto the table top (1.0-1.6 s), rests, and lifts off (3.4-4.0 s)."""
    t = np.arange(0, 5.0, 1 / RATE)
    z = 0.65 + standoff + np.where(t < 2.5, min_jerk(t, 1.0, 1.6, 0.30, 0.0), min_jerk(t, 3.4, 4.0, 0.0, 0.30))
    points = np.stack([np.full_like(t, 0.3), np.full_like(t, 0.2), z], axis=1)
    points += np.random.default_rng(seed).normal(0, noise_m, points.shape)
    if gap is not None:
        points[(t >= gap[0]) & (t < gap[1])] = np.nan
    return t, points


def contact_intervals(t, state):
    starts, stops, values = runs(state)
    return [(t[a], t[b - 1]) for a, b, v in zip(starts, stops, values) if v]


def test_hand_placed_rested_and_lifted_with_noise_and_a_long_gap():
    t, points = hand_on_top(gap=(2.0, 2.9))
    result, offset = detect_link(t, points, BOX, PARAMS)
    intervals = contact_intervals(t, result.in_contact)
    assert len(intervals) == 1, intervals                  # the 0.9 s gap does not split the contact
    start, end = intervals[0]
    assert 1.40 <= start <= 1.62 and 3.38 <= end <= 3.60
    assert abs(offset) < 0.003
    resting = (t > 1.8) & (t < 1.95)
    assert np.all(np.asarray(surface_names(result.surface[resting])) == "obstacle_top")
    assert np.nanmax(np.abs(result.distance_m[resting])) < 0.01
    assert np.isnan(result.distance_m[(t > 2.1) & (t < 2.8)]).all()
    assert np.nanmedian(result.speed_mps[resting]) < 0.05
    assert np.nanmax(result.speed_mps) > 0.5                  # peak of a 30 cm move in 0.6 s is 0.94 m/s


def test_skin_marker_standoff_is_estimated_while_resting():
    t, points = hand_on_top(standoff=0.025, seed=1)
    result, offset = detect_link(t, points, BOX, PARAMS)
    assert offset == pytest.approx(0.025, abs=0.003)
    assert len(contact_intervals(t, result.in_contact)) == 1


def test_link_that_never_comes_close_is_never_in_contact():
    t, points = hand_on_top(standoff=0.12, seed=2)
    result, offset = detect_link(t, points, BOX, PARAMS)
    assert offset == 0.0 and not result.in_contact.any()


def test_contact_boundaries_move_to_where_the_point_rests():
    t = np.arange(0, 2.0, 0.01)
    gated = (t >= 0.50) & (t < 1.60)                 # what the distance gates saw
    speed_ = np.where((t >= 0.58) & (t < 1.47), 0.01, 0.3)
    speed_[100] = 0.3                                 # one noisy fast sample while resting does not split it
    speed_[[52, 53]] = 0.01                           # a 20 ms dip while still arriving is no rest
    out = settle_runs(t, gated, speed_, PARAMS)
    on = t[out]
    assert on[0] == pytest.approx(0.58) and on[-1] == pytest.approx(1.46)
