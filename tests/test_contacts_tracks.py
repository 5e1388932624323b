"""Contact-point tracks: the Xsens body-model point, the skin-marker offset, and the reconciliation."""

import numpy as np
import pandas as pd
import pytest

from mcplan.config import load_config
from schemas.ingest import marker_columns, segment_columns
from stages.contacts.tracks import Recordings, link_tracks, quat_to_matrix, reconcile, resample, xsens_point

PARAMS = load_config()["contacts"]
H = 1.75


def yaw_quat(angle):
    return np.stack([np.cos(angle / 2), 0 * angle, 0 * angle, np.sin(angle / 2)], axis=1)


def test_quaternion_w_first_rotates_x_to_y_by_90_degrees_about_z():
    r = quat_to_matrix(yaw_quat(np.array([np.pi / 2])))[0]
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_model_point_turns_with_its_segment():
    angle = np.linspace(0, np.pi / 2, 5)
    cols = segment_columns("LeftFoot")
    data = np.column_stack([np.full(5, 1.0), np.zeros(5), np.full(5, 0.0683), yaw_quat(angle)])
    segments = pd.DataFrame(data, columns=cols)
    points, _rot = xsens_point(segments, {"segment": "LeftFoot", "point": [0.02, 0.0, -0.039]}, H)
    np.testing.assert_allclose(points[0], [1.035, 0.0, 0.0], atol=1e-4)   # 3.5 cm ahead of the ankle, on the floor
    np.testing.assert_allclose(points[-1], [1.0, 0.035, 0.0], atol=1e-4)  # turned 90 degrees: 3.5 cm to the left


def test_resample_interpolates_but_never_across_a_long_gap():
    t_from = np.array([0.0, 0.01, 0.02, 0.30, 0.31])
    values = np.array([[0.0], [1.0], [2.0], [30.0], [31.0]]) * np.ones((1, 3))
    out = resample(t_from, values, np.array([0.005, 0.015, 0.1, 0.305, 0.4]), max_gap_s=0.05)
    np.testing.assert_allclose(out[:2, 0], [0.5, 1.5])
    assert np.isnan(out[2]).all() and out[3, 0] == pytest.approx(30.5) and np.isnan(out[4]).all()


def test_marker_carries_the_model_point_and_xsens_fills_its_gap():
    n = 200
    angle = np.linspace(0, 1.0, n)
    rot = quat_to_matrix(yaw_quat(angle))
    truth = np.column_stack([np.linspace(0, 0.5, n), np.zeros(n), np.full(n, 0.65)])
    skin = np.array([0.0, 0.0, 0.02])                     # marker 2 cm above the contact point, in the segment frame
    marker = truth + rot @ skin
    model = truth + np.array([0.03, -0.01, 0.0])          # the Xsens world is 3 cm off the obstacle frame
    marker[80:120] = np.nan
    points, source = reconcile(marker, model + rot @ np.zeros(3), rot, PARAMS)
    assert list(source[:80]) == ["markers"] * 80 and set(source[80:120]) == {"xsens"}
    # the segment turns by 1 rad, so the skin offset (segment frame) and the world shift separate:
    # marker frames carry the contact point, the gap is filled by the shifted-back model point
    np.testing.assert_allclose(points, truth, atol=0.0005)


def test_markers_alone_give_a_track_on_their_own_clock():
    t = np.arange(0, 1, 0.01)
    columns = {"time_s": t}
    for link, spec in PARAMS["link_points"].items():
        x, y, z, valid, filled = marker_columns(spec["markers"][0])
        columns.update({x: np.full_like(t, 0.1), y: t, z: np.full_like(t, 0.02), valid: t < 0.5, filled: t >= 0.9})
    times, tracks = link_tracks(Recordings(None, pd.DataFrame(columns)), PARAMS, H)
    assert np.array_equal(times, t)
    lhand = tracks["LHand"]
    assert (lhand.source[:50] == "markers").all() and (lhand.source[50:90] == "none").all()
    assert (lhand.source[90:] == "markers").all()                   # gap-filled by ingest: used
    assert np.isnan(lhand.points[60]).all() and lhand.points[10, 1] == pytest.approx(0.1)
