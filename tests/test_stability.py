"""Contact stability measure (stages/stability) against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stages.stability import ContactPoint, StabilityEvaluator, point_contacts_on_frame, rectangle_corners
from stages.stability.measure import GRAVITY

PARAMS = {"cone_edges": 4, "directions": 8, "margin_cap_n": 1000.0, "com_margin_cap_m": 1.0,
          "solver_tolerance": 1e-9}
MU = 0.5
UP = np.array([0.0, 0.0, 1.0])


def point_mass(mass: float = 10.0, height: float = 0.5, x: float = 0.0):
    """A free-flying point mass (tiny inertia) placed at (x, 0, height)."""
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(joint, pin.Inertia(mass, np.zeros(3), np.eye(3) * 1e-6), pin.SE3.Identity())
    q = pin.neutral(model)
    q[0], q[2] = x, height
    return model, q


def floor_square(half: float, centre=(0.0, 0.0)):
    return [ContactPoint(f"c{k}", 1, np.array([centre[0] + sx * half, centre[1] + sy * half, 0.0]), UP)
            for k, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])]


def evaluator(model, backend="daqp", **overrides):
    return StabilityEvaluator(model, {**PARAMS, "backend": backend, **overrides}, friction=MU)


@pytest.mark.parametrize("backend", ["daqp", "clarabel"])
def test_wide_stance_friction_binds(backend):
    """Point mass m = 10 kg at 0.5 m over four floor points at (+-0.6, +-0.6).

    Tipping needs a push W a / h = W 0.6 / 0.5 = 1.2 W, so friction binds first.  The pyramid's edges
    lie along x and y (n + mu t, t = +-x, +-y): along x the contacts can push back with at most
    mu f_n each, in total mu W = 49.05 N; along a diagonal the pyramid allows only mu / sqrt(2) of the
    normal force in that direction: mu W / sqrt(2) = 34.68 N, the weakest direction.
    The CoM may shift to the polygon edge: 0.6 m along an axis, 0.6 sqrt(2) m along a diagonal.
    """
    model, q = point_mass(10.0, 0.5)
    W = 10.0 * GRAVITY
    result = evaluator(model, backend).evaluate(q, floor_square(0.6))
    assert result.feasible and result.status == "stable"
    np.testing.assert_allclose(result.margins_n[0::2], MU * W, rtol=1e-6)
    np.testing.assert_allclose(result.margins_n[1::2], MU * W / np.sqrt(2), rtol=1e-6)
    assert result.margin_n == pytest.approx(MU * W / np.sqrt(2), rel=1e-6)       # 34.68 N
    np.testing.assert_allclose(result.com_margins_m[0::2], 0.6, rtol=1e-6)
    np.testing.assert_allclose(result.com_margins_m[1::2], 0.6 * np.sqrt(2), rtol=1e-6)
    assert result.com_margin_m == pytest.approx(0.6, rel=1e-6)
    assert result.torque_ratio == 0.0                                             # no actuated joint
    np.testing.assert_allclose(result.forces.sum(axis=0), [0, 0, W], atol=1e-6)


@pytest.mark.parametrize("backend", ["daqp", "clarabel"])
def test_narrow_stance_tipping_binds(backend):
    """Four points at (+-0.1, +-0.1), CoM 0.5 m high: a push s tips the mass over an edge when
    s h > W a, so the margin along an axis is W 0.1 / 0.5 = 0.2 W = 19.62 N (friction would allow
    0.5 W); along a diagonal the lever is 0.1 sqrt(2): 27.75 N.  The weakest is 19.62 N."""
    model, q = point_mass(10.0, 0.5)
    W = 10.0 * GRAVITY
    result = evaluator(model, backend).evaluate(q, floor_square(0.1))
    np.testing.assert_allclose(result.margins_n[0::2], 0.2 * W, rtol=1e-6)
    np.testing.assert_allclose(result.margins_n[1::2], 0.2 * W * np.sqrt(2), rtol=1e-6)
    assert result.margin_n == pytest.approx(19.62, rel=1e-6)
    assert result.com_margin_m == pytest.approx(0.1, rel=1e-6)


def test_com_outside_the_feet_has_no_equilibrium():
    """The CoM 0.3 m beside a 0.2 m square of floor contacts: no contact forces can balance gravity."""
    model, q = point_mass(10.0, 0.5, x=0.3)
    for backend in ("daqp", "clarabel"):
        result = evaluator(model, backend).evaluate(q, floor_square(0.1))
        assert result.status == "no_equilibrium" and not result.feasible
        assert result.margin_n == 0.0 and result.torque_ratio == np.inf


def test_hand_on_a_table_increases_the_margin():
    """CoM at x = 0.08 over feet spanning x in [-0.1, 0.1]: a forward push tips it over the toes at
    s = W (0.1 - 0.08) / 0.5 = 0.04 W = 3.92 N, the weakest direction.  A hand on a table ahead
    (x = 0.5, z = 0.4, pushing up) props the forward tip.  Every feet-only equilibrium stays
    available, so no direction can lose margin; the sideways tip over the feet's side edge
    (0.2 W = 19.62 N without the hand) bounds the new weakest direction from below."""
    model, q = point_mass(10.0, 0.5, x=0.08)
    W = 10.0 * GRAVITY
    feet = floor_square(0.1)
    hand = ContactPoint("hand", 1, np.array([0.5, 0.0, 0.4]), UP)
    ev = evaluator(model)
    alone, with_hand = ev.evaluate(q, feet), ev.evaluate(q, feet + [hand])
    assert alone.margin_n == pytest.approx(0.04 * W, rel=1e-6)
    assert alone.margins_n.argmin() == 0                                   # forward (+x) is the weakest
    assert np.all(with_hand.margins_n >= alone.margins_n - 1e-6)
    assert with_hand.margin_n >= 0.2 * W - 1e-6
    assert with_hand.margins_n[0] > 10 * alone.margins_n[0]
    clarabel = evaluator(model, "clarabel").evaluate(q, feet + [hand])
    np.testing.assert_allclose(clarabel.margins_n, with_hand.margins_n, rtol=1e-6)


def arm_robot(arm_mass: float, arm_length: float):
    """A 5 kg base (free-flyer) with a horizontal arm: a y-axis revolute joint at the base and a point
    mass at x = arm_length on the arm.  Effort limit 50 Nm."""
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(base, pin.Inertia(5.0, np.zeros(3), np.eye(3) * 1e-3), pin.SE3.Identity())
    shoulder = model.addJoint(base, pin.JointModelRY(), pin.SE3.Identity(), "shoulder",
                              np.array([50.0]), np.array([4.0]), np.array([-3.0]), np.array([3.0]))
    model.appendBodyToJoint(shoulder, pin.Inertia(arm_mass, np.array([arm_length, 0, 0]), np.eye(3) * 1e-6),
                            pin.SE3.Identity())
    q = pin.neutral(model)
    q[2] = 0.1
    return model, q


def test_equilibrium_only_beyond_the_effort_limit_is_rejected():
    """The arm's joint must hold m g L whatever the contact forces (they act on the base):
    10 kg at 1 m needs 98.1 Nm = 1.962 x the 50 Nm limit -> rejected; 2 kg at 1 m needs 19.62 Nm -> 0.392."""
    feet = [ContactPoint(f"c{k}", 1, np.array([x, y, 0.0]), UP) for k, (x, y) in
            enumerate([(-0.5, -0.5), (-0.5, 0.5), (1.5, -0.5), (1.5, 0.5)])]
    heavy_model, q = arm_robot(10.0, 1.0)
    heavy = evaluator(heavy_model).evaluate(q, feet)
    assert heavy.status == "torque_limit" and not heavy.feasible
    assert heavy.torque_ratio == pytest.approx(10.0 * GRAVITY * 1.0 / 50.0, rel=1e-6)
    assert abs(heavy.torques[0]) == pytest.approx(98.1, rel=1e-6)
    light_model, q = arm_robot(2.0, 1.0)
    light = evaluator(light_model).evaluate(q, feet)
    assert light.feasible and light.torque_ratio == pytest.approx(0.3924, rel=1e-6)


def sole_contacts(robot, data):
    """Four corners of each 0.2 x 0.1 m sole box bottom (the box centre is 3 cm ahead of the sole frame)."""
    contacts = []
    for link, frame in (("LFoot", "l_sole"), ("RFoot", "r_sole")):
        contacts += point_contacts_on_frame(robot.model, data, robot.frame_id(frame),
                                            rectangle_corners(0.2, 0.1, centre=(0.03, 0.0)), UP, link)
    return contacts


def test_coman_standing_is_stable_and_consistent_with_pinocchio(robot):
    """COMAN at home on both soles: stable, torques well below 50 Nm; the equilibrium forces satisfy
    Pinocchio's floating-base equation (base rows of g(q) - sum J^T f vanish) and give the reported torques."""
    q = robot.home_q()
    data = robot.forward(q)
    contacts = sole_contacts(robot, data)
    ev = StabilityEvaluator(robot.model, {**PARAMS, "backend": "daqp"}, friction=MU,
                            effort_limit=robot.model.effortLimit)
    result = ev.evaluate(q, contacts)
    assert result.feasible and result.margin_n > 5.0 and 0.02 < result.com_margin_m < 0.1
    assert result.torque_ratio < 0.5
    model = robot.model
    pin.computeJointJacobians(model, data, q)
    generalized = pin.computeGeneralizedGravity(model, data, q).copy()
    for contact, force in zip(contacts, result.forces):
        jac = pin.getJointJacobian(model, data, contact.joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        offset = contact.position - data.oMi[contact.joint_id].translation
        point_jac = jac[:3] + np.cross(jac[3:].T, offset).T
        generalized -= point_jac.T @ force
    assert np.abs(generalized[:6]).max() < 1e-6
    np.testing.assert_allclose(generalized[6:], result.torques, atol=1e-6)


def test_backends_agree_on_coman(robot):
    """DAQP block by block and the single Clarabel LP give the same margins and torque ratio."""
    q = robot.home_q()
    data = robot.forward(q)
    contacts = sole_contacts(robot, data)
    results = [StabilityEvaluator(robot.model, {**PARAMS, "backend": b}, friction=MU).evaluate(q, contacts)
               for b in ("daqp", "clarabel")]
    np.testing.assert_allclose(results[0].margins_n, results[1].margins_n, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(results[0].com_margins_m, results[1].com_margins_m, rtol=1e-6, atol=1e-7)
    assert results[0].torque_ratio == pytest.approx(results[1].torque_ratio, rel=1e-5)


def test_margin_without_com_blocks_is_unchanged():
    """Skipping the CoM-shift LPs (for speed) leaves the disturbance margin and torque ratio as they were."""
    model, q = point_mass(10.0, 0.5)
    full = evaluator(model).evaluate(q, floor_square(0.1))
    quick = evaluator(model, com_margin=False).evaluate(q, floor_square(0.1))
    np.testing.assert_allclose(quick.margins_n, full.margins_n, rtol=1e-9)
    assert np.isnan(quick.com_margin_m) and quick.torque_ratio == full.torque_ratio
