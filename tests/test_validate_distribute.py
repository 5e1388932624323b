"""The internal-force distribution loop: its QP on hand-made forces, and its offsets on the COMAN model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from helpers import handmade
from mcplan.config import load_config
from schemas.transitions import SURFACES
from stages.ik.qp import make_backend
from stages.validate.distribute import InternalForces, nearest_distribution
from stages.validate.plan_input import PlannedContact, load_plan

UP = np.array([0.0, 0.0, 1.0])
TOP = SURFACES.index("obstacle_top")


def _net(forces, points):
    moment = sum(np.cross(p - points[0], f) for p, f in zip(points, forces))
    return np.concatenate([forces.sum(axis=0), moment])


def test_nearest_distribution_moves_friction_off_a_sliding_contact_and_keeps_the_net_wrench():
    """A hand pushing 10 N at mu = 0.5 (5 N of friction along x) and a knee 0.4 m away pushing 100 N with
    5 N of friction the other way: in cones of 0.6 mu the hand may keep 2.12 N per tangent, so the QP moves
    the rest onto the knee; the net force and moment stay as measured."""
    qp = make_backend("daqp")
    points = np.array([[0.0, 0.0, 0.25], [-0.4, 0.0, 0.25]])
    measured = np.array([[5.0, 0.0, 10.0], [-5.0, 0.0, 100.0]])
    mu = 0.6 * 0.5 / np.sqrt(2.0)
    wanted = nearest_distribution(measured, points, np.array([UP, UP]), mu, 5.0, qp)
    np.testing.assert_allclose(_net(wanted, points), _net(measured, points), atol=1e-7)
    for force in wanted:
        assert abs(force[0]) <= mu * force[2] + 1e-7 and abs(force[1]) <= mu * force[2] + 1e-7
    assert wanted[0, 0] == pytest.approx(mu * wanted[0, 2], abs=1e-6)   # the hand's cone binds
    assert abs(wanted[1, 0] + wanted[0, 0]) < 1e-7                      # no net tangential force appears
    # forces already inside the cones are left as they are; impossible ones give None
    inside = np.array([[1.0, 0.5, 20.0], [-1.0, -0.5, 80.0]])
    np.testing.assert_allclose(nearest_distribution(inside, points, np.array([UP, UP]), mu, 5.0, qp), inside,
                               atol=1e-7)
    pulled = np.array([[10.0, 0.0, 10.0], [10.0, 0.0, 10.0]])             # 20 N sideways on 20 N of weight
    assert nearest_distribution(pulled, points, np.array([UP, UP]), mu, 5.0, qp) is None


@pytest.fixture()
def loop(tmp_path, robot):
    plan = load_plan(*handmade.standing_plan(tmp_path, robot, duration_s=0.5), robot.joint_names)
    params = load_config(None, ())["validate"]
    kp = np.full(len(plan.joint_names), 600.0)
    return InternalForces(robot, plan, [s.name for s in robot.shapes], params, kp, 0.5), params, plan


def _contacts(robot, q, links):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return {link: PlannedContact(1, link, "obstacle_top", data.oMf[robot.contact_links[link].frame_id].translation,
                                 UP) for link in links}


def test_offsets_realise_the_internal_force_change_and_stay_still_inside_the_cones(loop, robot):
    distribute, params, plan = loop
    q = plan.q_at(robot, 0.0)
    active = _contacts(robot, q, ["LHand", "RHand", "LKnee"])
    shapes = {link: distribute.shape_of[link] for link in active}
    force = np.zeros((len(robot.shapes), len(SURFACES)))
    friction = np.zeros((len(robot.shapes), 3))
    for link, newtons in (("LHand", 20.0), ("RHand", 20.0), ("LKnee", 100.0)):
        force[shapes[link], TOP] = newtons
    friction[shapes["LHand"]] = [1.0, 0.0, 0.0]
    friction[shapes["LKnee"]] = [-1.0, 0.0, 0.0]
    assert np.abs(distribute.update(active, 0.0, force, friction, 0.1)).max() < 1e-12  # well inside the shrunk cones: no change
    friction[shapes["LHand"]] = [10.0, 0.0, 0.0]                             # the hand at mu
    friction[shapes["LKnee"]] = [-10.0, 0.0, 0.0]
    offset = distribute.update(active, 0.0, force, friction, 0.1).copy()
    assert np.abs(offset).max() > 1e-4
    # the offsets are the servo torques of the change: tau = kp o / (gain dt) = -sum J' (f* - f)
    measured = np.array([force[shapes[l], TOP] * UP + friction[shapes[l]] for l in active])
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    points = np.array([data.oMf[robot.contact_links[l].frame_id].translation for l in active])
    wanted = nearest_distribution(measured, points, np.array([UP] * 3), distribute.mu, distribute.min_force,
                                  distribute.qp)
    torque = np.zeros(robot.model.nv)
    for link, change in zip(active, wanted - measured):
        frame = robot.contact_links[link].frame_id
        torque -= pin.getFrameJacobian(robot.model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3].T @ change
    np.testing.assert_allclose(600.0 * offset / (distribute.gain * 0.1), torque[distribute.columns], atol=1e-9)
    assert np.allclose(torque[:6], 0.0, atol=1e-9)   # an internal force: nothing pushes the floating base
    # a hand touching down: the offsets are held for distribute_touchdown_hold_s, then the loop goes on
    touched = {**active, "LElbow": _contacts(robot, q, ["LElbow"])["LElbow"]}
    force[distribute.shape_of["LElbow"], TOP] = 20.0
    np.testing.assert_array_equal(distribute.update(touched, 0.1, force, friction, 0.1), offset)
    assert not np.array_equal(distribute.update(touched, 0.1 + distribute.touchdown_hold, force, friction, 0.1),
                              offset)
    # a release: for distribute_release_hold_s the offsets fade at the loop's gain
    before = distribute.offset.copy()
    faded = distribute.update(active, 2.0, force, friction, 0.1)
    np.testing.assert_allclose(faded, before * (1.0 - distribute.gain * 0.1))


def test_a_contact_about_to_be_released_is_unloaded_onto_the_others():
    """A sole carrying 60 N midway between two knees of 100 N, the sole to be released: the QP leaves it
    distribute_release_force_n (15 N) and moves the other 45 N onto the knees, half each, so that the net
    force and moment stay; with nothing to release the same forces are left as they are."""
    qp = make_backend("daqp")
    points = np.array([[0.0, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
    measured = np.array([[0.0, 0.0, 60.0], [0.0, 0.0, 100.0], [0.0, 0.0, 100.0]])
    normals = np.array([UP] * 3)
    mu = 0.9 * 0.5 / np.sqrt(2.0)
    unloaded = nearest_distribution(measured, points, normals, mu, np.array([0.0, 5.0, 5.0]), qp,
                                    np.array([15.0, np.inf, np.inf]))
    np.testing.assert_allclose(unloaded[:, 2], [15.0, 122.5, 122.5], atol=1e-6)
    np.testing.assert_allclose(unloaded[:, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(_net(unloaded, points), _net(measured, points), atol=1e-7)
    np.testing.assert_allclose(nearest_distribution(measured, points, normals, mu, 5.0, qp), measured, atol=1e-7)
    # a release the others cannot take (both knees ahead of where the load acts): no solution
    lever = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.35, 0.0, 0.0]])
    assert nearest_distribution(measured, lever, normals, mu, np.array([0.0, 5.0, 5.0]), qp,
                                np.array([15.0, np.inf, np.inf])) is None
