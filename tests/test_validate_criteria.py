"""The validation criteria as pure functions, on hand-made numbers."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.transitions import SURFACES
from stages.validate import criteria as C

FLOOR, TOP, FRONT = (SURFACES.index(s) for s in ("floor", "obstacle_top", "obstacle_front"))


def test_criterion_compares_both_ways_and_none_passes():
    assert C.criterion(0.004, 0.005)["passed"] is True
    assert C.criterion(0.006, 0.005)["passed"] is False
    assert C.criterion(0.5, 1.0, ">=")["passed"] is False
    assert C.criterion(12.0, 1.0, ">=", "N")["passed"] is True
    empty = C.criterion(None, 1.0, ">=")
    assert empty["passed"] is True and empty["value"] is None
    with pytest.raises(ValueError):
        C.criterion(1.0, 1.0, "<")


def test_verdict_names_failed_criteria_in_order():
    results = {"a": C.criterion(1, 2), "b": C.criterion(3, 2), "c": C.criterion(0.5, 1, ">=")}
    assert C.verdict(results) == ("fail", ["b", "c"])
    assert C.verdict({"a": C.criterion(1, 2)}) == ("pass", [])


def test_base_deviation_distance_and_angle():
    plan_pos = np.zeros((3, 3))
    pos = np.array([[0.0, 0.0, 0.0], [0.03, 0.04, 0.0], [0.0, 0.0, -0.12]])
    half = np.radians(30.0) / 2  # 30 deg about y, and its negated (same rotation) quaternion
    quat = np.array([[1, 0, 0, 0], [np.cos(half), 0, np.sin(half), 0], [-np.cos(half), 0, -np.sin(half), 0]])
    distance, angle = C.base_deviation(pos, quat, plan_pos, np.tile([1.0, 0, 0, 0], (3, 1)))
    np.testing.assert_allclose(distance, [0.0, 0.05, 0.12], atol=1e-12)
    np.testing.assert_allclose(angle, [0.0, 30.0, 30.0], atol=1e-6)


def test_trunk_force_sums_surfaces_of_each_trunk_shape():
    force = np.zeros((2, 4, len(SURFACES)))
    force[1, 2, FLOOR], force[1, 2, FRONT] = 3.0, 4.0  # shape 2 on floor and front face
    force[1, 0, TOP] = 50.0                            # shape 0 is a foot, not trunk
    np.testing.assert_allclose(C.trunk_force(force, [2, 3]), [0.0, 7.0])
    np.testing.assert_allclose(C.trunk_force(force, []), [0.0, 0.0])


def test_window_mask_takes_nearest_sample_when_window_is_empty():
    t = np.arange(0, 1.0, 0.1)
    assert C.window_mask(t, 0.5, 0.2).sum() == 3
    only = C.window_mask(t, 0.52, 0.0)
    assert only.sum() == 1 and only[5]


def test_stage_fidelity_averages_force_distance_and_flags_other_shapes():
    n, shapes = 4, 3
    force = np.zeros((n, shapes, len(SURFACES)))
    force[:, 0, FLOOR] = [100, 110, 120, 130]       # shape 0 = LFoot on the floor: mean 115 N
    force[:, 1, FRONT] = [2.0, 2.0, 2.0, 2.0]       # shape 1 = LHand pushes the front face, not the top
    force[:, 2, TOP] = [0.0, 6.0, 6.0, 0.0]         # shape 2 belongs to no planned link: mean 3 N
    frames = np.zeros((n, 8, 3))
    frames[:, 2] = [0.1, 0.0, 0.25 + 0.01]          # LHand frame 1 cm above its planned point
    planned = [{"link": 0, "surface": FLOOR, "point": (0.0, 0.0, 0.0)},
               {"link": 2, "surface": TOP, "point": (0.1, 0.0, 0.25)}]
    result = C.stage_fidelity(force, frames, np.ones(n, bool), planned, {0: 0, 2: 1})
    foot, hand = result["contacts"]
    assert foot["force_n"] == pytest.approx(115.0) and foot["distance_m"] == pytest.approx(0.0)
    assert hand["force_n"] == 0.0 and hand["touching_surface"] == FRONT
    assert hand["distance_m"] == pytest.approx(0.01)
    assert result["unplanned"] == {2: pytest.approx(3.0)}


def test_final_floor_force_ignores_planned_floor_shapes_and_the_plan_part():
    force = np.zeros((3, 3, len(SURFACES)))
    force[:, 0, FLOOR] = 140.0           # a planned foot
    force[0, 1, FLOOR] = 30.0            # shape 1 on the floor before the final hold: not judged
    force[2, 2, FLOOR] = 0.4             # shape 2 grazes the floor during the final hold
    final = np.array([False, True, True])
    assert C.final_floor_force(force, final, {0}) == pytest.approx(0.4)
    assert C.final_floor_force(force, final, {0, 2}) == 0.0
    assert C.final_floor_force(force, np.zeros(3, bool), set()) == 0.0


def test_base_drift_from_start_of_final_hold():
    pos = np.array([[0.0, 0, 0.5], [0.2, 0, 0.5], [0.203, 0.004, 0.5], [0.2, 0.0, 0.5]])
    final = np.array([False, True, True, True])
    assert C.base_drift(pos, final) == pytest.approx(0.005)


def test_contact_phases():
    assert C.contact_phases(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert C.contact_phases(np.zeros(3, bool)) == []


def test_phase_slip_is_tangential_and_only_while_touching():
    # a hand on the top: sinks 3 mm (no slip), slides 2 cm along x, then lifts 5 cm away (not touching)
    frames = np.array([[0.10, 0, 0.25], [0.10, 0, 0.247], [0.12, 0, 0.247], [0.30, 0, 0.30]])
    force = np.zeros((4, len(SURFACES)))
    force[:3, TOP] = 20.0
    assert C.phase_slip(frames, force, 1.0) == pytest.approx(0.02)
    # the same motion against the front face: x is its normal (pressing, no slip), the 3 mm down is slip
    force_front = np.zeros((4, len(SURFACES)))
    force_front[:3, FRONT] = 20.0
    assert C.phase_slip(frames, force_front, 1.0) == pytest.approx(0.003)
    assert C.phase_slip(frames, np.zeros((4, len(SURFACES))), 1.0) == 0.0


def test_integrated_velocity_holds_each_sample_until_the_next():
    velocity = np.array([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, -0.2, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(C.integrated(velocity, 0.01),
                               [[0, 0, 0], [0.001, 0, 0], [0.002, 0, 0], [0.002, -0.002, 0]], atol=1e-15)


def test_contact_set_phases_split_where_the_planned_set_changes():
    active = np.array([[1, 0], [1, 0], [1, 1], [1, 1], [0, 1]], bool)
    assert C.contact_set_phases(active) == [(0, 2), (2, 4), (4, 5)]
    assert C.contact_set_phases(np.zeros((0, 2), bool)) == []


def test_runs_of_splits_where_any_label_changes():
    stage = np.array([1, 1, 1, 2, 2, 2])
    phase = np.array(["shift", "shift", "lift", "lift", "lift", "hold"])
    assert C.runs_of(stage, phase) == [(0, 2), (2, 3), (3, 5), (5, 6)]
    assert C.runs_of(stage) == [(0, 3), (3, 6)]
    assert C.runs_of(np.zeros(0)) == []


def test_largest_slides_measures_each_plan_phase_on_its_own():
    n = 6
    track = np.zeros((n, 2, 3))
    track[:, 0, 0] = [0.0, 0.01, 0.02, 0.03, 0.02, 0.01]   # link 0: 2 cm out in phase 1, 2 cm back in phase 2
    track[:, 1, 1] = [0.0, 0.0, 0.0, 0.0, 0.004, 0.05]     # link 1: 4 mm, then lifts off and is released
    force = np.zeros((n, 2, len(SURFACES)))
    force[:, :, TOP] = 20.0
    force[5, 1, TOP] = 0.5
    active = np.ones((n, 2), bool)
    active[5, 1] = False
    runs = [(0, 3), (3, 6)]
    slides = C.largest_slides(track, force, active, 1.0, runs, count=5)
    assert [(start, end, link) for _, start, end, link in slides] == [(0, 3, 0), (3, 6, 0), (3, 6, 1)]
    np.testing.assert_allclose([slip for slip, *_ in slides], [0.02, 0.02, 0.004])
    assert C.largest_slides(track, force, active, 1.0, runs, count=1) == slides[:1]
    assert C.largest_slides(track, force, np.zeros((n, 2), bool), 1.0, runs, count=5) == []


def test_support_slip_takes_worst_phase_per_link():
    n = 6
    frames = np.zeros((n, 2, 3))
    frames[:, 0, 0] = [0, 0.001, 0.002, 0.0, 0.03, 0.035]  # link 0: phase 1 slides 2 mm, phase 2 slides 5 mm
    force = np.zeros((n, 2, len(SURFACES)))
    force[:, 0, FLOOR] = 100.0
    active = np.zeros((n, 2), bool)
    active[:3, 0] = True
    active[4:, 0] = True
    slip, where = C.support_slip(frames, force, active, 1.0)
    np.testing.assert_allclose(slip, [0.005, 0.0], atol=1e-12)
    assert where == [(4, 6), None]


def test_support_slip_restarts_when_another_link_is_placed():
    # link 0 is held throughout and creeps 4 mm per sample; link 1 is placed at sample 3. Per contact
    # phase link 0 slides 8 mm (samples 0-2) and 8 mm (3-5); over its whole hold it slides 20 mm.
    n = 6
    frames = np.zeros((n, 2, 3))
    frames[:, 0, 0] = 0.004 * np.arange(n)
    force = np.zeros((n, 2, len(SURFACES)))
    force[:, 0, TOP] = 30.0
    force[3:, 1, TOP] = 30.0
    active = np.zeros((n, 2), bool)
    active[:, 0] = True
    active[3:, 1] = True
    slip, where = C.support_slip(frames, force, active, 1.0)
    np.testing.assert_allclose(slip, [0.008, 0.0], atol=1e-12)
    assert where == [(0, 3), (3, 6)]
    hold, _ = C.support_slip(frames, force, active, 1.0, whole_hold=True)
    np.testing.assert_allclose(hold, [0.020, 0.0], atol=1e-12)


def test_tracking_error_mean_over_samples_and_links():
    frames = np.zeros((2, 2, 3))
    planned = np.zeros((2, 2, 3))
    planned[:, 1, 2] = 0.04  # link 1 is 4 cm off everywhere
    mean, per_link = C.tracking_error(frames, planned)
    assert mean == pytest.approx(0.02)
    np.testing.assert_allclose(per_link, [0.0, 0.04])


def test_saturation_fraction_per_joint():
    torque = np.array([[50.0, 10.0], [-50.0, 49.0], [20.0, 49.99], [0.0, -50.0]])
    np.testing.assert_allclose(C.saturation_fraction(torque, np.array([50.0, 50.0]), 0.999), [0.5, 0.5])


def test_slip_keeps_reference_through_chatter_but_not_through_a_regrasp():
    frames = np.zeros((8, 3))
    frames[:, 0] = [0.0, 0.002, 0.004, 0.006, 0.10, 0.10, 0.103, 0.104]
    force = np.zeros((8, len(SURFACES)))
    force[[0, 2, 3], FLOOR] = 50.0   # touching, one-sample break at 1 (chatter)
    force[[6, 7], FLOOR] = 50.0      # lifted for 2 samples at 4-5, placed again 10 cm further on
    assert C.touching_runs(force.sum(axis=1) > 1.0, 1) == [(0, 4), (6, 8)]
    assert C.phase_slip(frames, force, 1.0, max_gap=1) == pytest.approx(0.006)
    assert C.phase_slip(frames, force, 1.0, max_gap=0) == pytest.approx(0.002)  # every run afresh
    assert C.phase_slip(frames, force, 1.0, max_gap=3) == pytest.approx(0.104)  # one run: the regrasp is slip


def test_friction_limit_time_counts_planned_touching_samples_at_mu():
    """Two links over 1 s at 100 Hz, mu 0.5, ratio 0.95: link 0 pushes 10 N with 4.0 N of friction (0.8 mu),
    except 30 samples at 5 N (mu, sliding) of which 10 fall where it is not planned; link 1 rubs at mu but
    touches with only 0.5 N, below the 1 N of a touch."""
    n, dt = 100, 0.01
    force = np.zeros((n, 2))
    force[:, 0], force[:, 1] = 10.0, 0.5
    friction = np.zeros((n, 2, 3))
    friction[:, 0, 0] = 4.0
    friction[40:70, 0, 1] = 3.0          # |(4, 3)| = 5 N = mu x 10 N
    friction[:, 1, 0] = 0.25
    planned = np.ones((n, 2), bool)
    planned[60:, 0] = False
    limited = C.at_friction_limit(friction, force, touch_n=1.0, mu=0.5, ratio=0.95)
    assert limited[:, 0].sum() == 30 and not limited[:, 1].any()
    seconds = C.friction_limit_time(limited, planned, dt=dt)
    np.testing.assert_allclose(seconds, [0.20, 0.0])


def test_slip_split_separates_sliding_at_the_friction_limit_from_creep_below_it():
    """One link on the obstacle top over 1 s at 100 Hz: it slides 10 mm/s along x for 0.2 s at the friction
    limit, and creeps 2 mm/s along y over the other samples (79 of them count: the last sample's velocity
    holds beyond the run). A second link has no slip phase."""
    n, dt = 100, 0.01
    velocity = np.zeros((n, 2, 3))
    limited = np.zeros((n, 2), bool)
    limited[20:40, 0] = True
    velocity[20:40, 0, 0] = 0.010
    velocity[~limited[:, 0], 0, 1] = 0.002
    force = np.zeros((n, 2, len(SURFACES)))
    force[:, 0, TOP] = 10.0
    sliding, creeping = C.slip_split(velocity, limited, force, 1.0, [(0, n), None], dt)
    np.testing.assert_allclose(sliding, [0.0020, 0.0])
    np.testing.assert_allclose(creeping, [0.00158, 0.0])
    total = C.phase_slip(C.integrated(velocity[:, 0], dt), force[:, 0], 1.0)
    assert total == pytest.approx(np.hypot(0.0020, 0.00158))  # the parts are perpendicular here
