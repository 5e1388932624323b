"""Every limit of stages/ik/limits.py: its rows G v <= h against finite differences of the quantity it
constrains along random velocities, and the step that obeys them keeping that quantity in range."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stages.ik import (CollisionDamper, CollisionModel, ConfigurationLimit, DamperSettings, Kinematics, PairGroup,
                       VelocityLimit, box_obstacle, floor_obstacle, non_penetration, obstacle_avoidance,
                       robot_damper, robot_shapes, self_collision)
from stages.ik.limits import vector_joints

DT = 0.05
WIDE = DamperSettings(influence_distance=10.0, safety_distance=0.01, gain=0.5)  # every pair gives a row


@pytest.fixture(scope="module")
def collision(robot):
    obstacles = [floor_obstacle("floor", 0.0), box_obstacle("box", (0.8, 1.2, 0.25), (0.4, 0.0, 0.125))]
    return CollisionModel(robot_shapes(robot.shapes), obstacles, robot.self_collision_pairs)


def random_state(robot, seed, lift=(0.0, 0.0, 0.0)):
    """A configuration inside the limits (base moved by `lift`) and a random unit velocity."""
    rng = np.random.default_rng(seed)
    q = robot.random_q(rng, base_pos=np.asarray(lift, float), margin=0.2)
    v = rng.normal(size=robot.model.nv)
    return q, v / np.linalg.norm(v)


def rate_along(model, quantity, q, v, step):
    """d/dt quantity(q) along the velocity v, by central differences of pin.integrate."""
    return (quantity(pin.integrate(model, q, v * step)) - quantity(pin.integrate(model, q, -v * step))) / (2 * step)


# -- box limits --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("gain", [1.0, 0.3])
def test_configuration_limit_rows_are_the_joint_rates(robot, gain):
    """Rows [I; -I] on the 1-dof joints: G v is (dq/dt, -dq/dt) along v; h is gain times the remaining range
    over dt, so a step v dt that obeys the rows moves each joint at most `gain` of the way to its limit."""
    model = robot.model
    limit = ConfigurationLimit(model, gain=gain)
    q_idx, v_idx, _ = vector_joints(model)
    for seed in range(4):
        q, v = random_state(robot, seed)
        kin = Kinematics(model).update(q)
        constraint = limit.compute_qp_inequalities(kin, DT)
        rate = rate_along(model, lambda x: x[q_idx], q, v, 1e-6)
        assert len(constraint.G) == 2 * len(q_idx)
        assert np.abs(constraint.G @ v - np.concatenate([rate, -rate])).max() < 1e-6
        upper, lower = model.upperPositionLimit[q_idx], model.lowerPositionLimit[q_idx]
        assert np.allclose(constraint.h, np.concatenate([gain * (upper - q[q_idx]), gain * (q[q_idx] - lower)]) / DT)
        # the fastest step the rows allow, towards each limit in turn
        for sign in (1.0, -1.0):
            lb, ub = limit.velocity_bounds(kin, DT)
            moved = pin.integrate(model, q, (ub if sign > 0 else lb).clip(-1e3, 1e3) * DT)[q_idx]
            target = upper if sign > 0 else lower
            assert np.allclose(moved - q[q_idx], gain * (target - q[q_idx]), atol=1e-12)


def test_configuration_limit_lets_a_joint_past_its_limit_come_back_only(robot):
    model = robot.model
    q_idx, v_idx, _ = vector_joints(model)
    q = robot.home_q()
    q[q_idx[0]] = model.upperPositionLimit[q_idx[0]] + 0.1     # beyond its upper limit
    limit = ConfigurationLimit(model, gain=0.5)
    lb, ub = limit.velocity_bounds(Kinematics(model).update(q), DT)
    assert ub[v_idx[0]] == 0.0 and lb[v_idx[0]] < 0.0
    assert limit.violation(q) == pytest.approx(0.1)
    assert limit.clip(q)[q_idx[0]] == model.upperPositionLimit[q_idx[0]]
    with pytest.raises(ValueError, match="gain"):
        ConfigurationLimit(model, gain=0.0)


def test_configuration_limit_with_its_own_bounds(robot):
    """A phase's narrowed range (any bounds, not the model's) is what the rows hold."""
    model = robot.model
    q_idx, v_idx, _ = vector_joints(model)
    q = robot.home_q()
    lower, upper = q - 0.01, q + 0.02
    limit = ConfigurationLimit(model, lower, upper, gain=1.0)
    lb, ub = limit.velocity_bounds(Kinematics(model).update(q), DT)
    assert np.allclose(ub[v_idx], 0.02 / DT) and np.allclose(lb[v_idx], -0.01 / DT)
    assert np.all(np.isinf(lb[:6])) and np.all(np.isinf(ub[:6]))   # the free-flyer has no position limit


def test_velocity_limit_rows_bound_the_tangent_velocity(robot):
    """G v is (v, -v) in the tangent space: d/dt of pin.difference(q0, q) along v; the free-flyer's six
    coordinates get the base speed bound, the joints the model's limits (capped)."""
    model = robot.model
    limit = VelocityLimit(model, base_velocity_limit=0.7)
    q, v = random_state(robot, 3)
    kin = Kinematics(model).update(q)
    constraint = limit.compute_qp_inequalities(kin, DT)
    rate = rate_along(model, lambda x: pin.difference(model, q, x), q, v, 1e-6)
    assert np.abs(constraint.G @ v - np.concatenate([rate, -rate])).max() < 1e-6
    _, v_idx, base = vector_joints(model)
    assert np.allclose(constraint.h[base], 0.7)
    assert np.allclose(constraint.h[v_idx], np.minimum(model.velocityLimit[v_idx], 1e6))


# -- collision dampers --------------------------------------------------------------------------------------


def check_damper_rows(robot, damper, seeds, lift, tolerance, min_rows):
    """G v = -d'(q) v for every row (pair, support point), checked on separated rows, and h = gain (d -
    safety) / dt with each pair's own settings."""
    model = robot.model
    checked = 0
    for seed in seeds:
        q, v = random_state(robot, seed, lift)
        kin = Kinematics(model).update(q)
        constraint = damper.compute_qp_inequalities(kin, DT)
        every = damper.measure(kin, cull=False)
        assert len(constraint.G) == len(every)   # influence 10 m: every row is active

        def distances(x):
            return damper.measure(Kinematics(model).update(x), cull=False).distance

        rate = rate_along(model, distances, q, v, 1e-4)
        separated = every.distance > 0.005
        assert np.abs(constraint.G @ v + rate)[separated].max() < tolerance
        expected_h = damper.gain[every.index] * (every.distance - damper.safety[every.index]) / DT
        assert np.allclose(constraint.h, expected_h)
        checked += int(separated.sum())
    assert checked >= min_rows


def test_self_collision_rows(robot, collision):
    """Self pairs (capsule pairs in closed form, the rest through FCL)."""
    damper = CollisionDamper(collision, [self_collision(collision, WIDE)])
    check_damper_rows(robot, damper, (15, 24, 25), (0.1, 0.0, 0.3), 2e-3, 60)


def test_obstacle_rows(robot, collision):
    """Every shape against the floor (closed form over support points) and the box (FCL's nearest pair and
    the support points)."""
    pairs = [(s.name, o) for s in robot.shapes for o in ("floor", "box")]
    damper = CollisionDamper(collision, [obstacle_avoidance(pairs, WIDE)])
    check_damper_rows(robot, damper, (15, 24, 25), (-0.2, 0.0, 0.6), 2e-3, 60)


def test_non_penetration_rows(robot, collision):
    """A contact's touching shape against its surface: always active (infinite influence), safety -depth."""
    group = non_penetration([("LFoot", "floor"), ("RFoot", "floor"), ("LForearm", "box")], 0.004, 0.3)
    assert group.settings.influence_distance == np.inf and group.settings.safety_distance == -0.004
    damper = CollisionDamper(collision, [group])
    check_damper_rows(robot, damper, (15, 24, 25), (0.1, 0.0, 0.3), 2e-3, 12)


def test_closed_form_rows_are_exact(robot, collision):
    """Capsule pairs and shape-floor pairs have closed forms: their rows agree with the differences to 1e-6."""
    capsules = [p for p in collision.self_pairs if collision.shapes[p[0]].is_capsule
                and collision.shapes[p[1]].is_capsule]
    floor = [(s.name, "floor") for s in robot.shapes]
    damper = CollisionDamper(collision, [PairGroup("self", tuple(capsules), WIDE), obstacle_avoidance(floor, WIDE)])
    check_damper_rows(robot, damper, (15, 24, 25), (0.0, 0.0, 0.6), 1e-6, 60)


def test_each_group_keeps_its_settings(robot, collision):
    """robot_damper: self pairs, obstacle avoidance and non-penetration (instead of avoidance) for the contact
    pairs; pairs set apart keep their own safety distance; distances() reports each group."""
    self_s, obstacle_s = DamperSettings(0.04, 0.012, 0.4), DamperSettings(0.06, 0.02, 0.6)
    contact = [("LFoot", "floor"), ("RFoot", "floor")]
    damper = robot_damper(collision, self_s, obstacle_s, contact_pairs=contact, allowed_penetration=0.003,
                          contact_gain=0.2)
    assert damper.group_names == ("self", "obstacle", "contact")
    by_pair = dict(zip(damper.pairs, zip(damper.group_of, damper.safety, damper.gain, damper.influence)))
    assert by_pair[("LFoot", "floor")] == ("contact", -0.003, 0.2, np.inf)
    assert by_pair[("LFoot", "box")] == ("obstacle", 0.02, 0.6, 0.06)
    assert by_pair[collision.self_pairs[0]] == ("self", 0.012, 0.4, 0.04)
    damper.set_safety_distance([("LForearm", "box")], 0.004)
    assert dict(zip(damper.pairs, damper.safety))[("LForearm", "box")] == 0.004
    kin = Kinematics(robot.model).update(robot.home_q())
    groups = damper.distances(kin)
    assert {p for p in groups["contact"].pairs} == set(contact)
    assert not set(groups["obstacle"].pairs) & set(contact)
    assert groups["contact"].minimum() == pytest.approx(0.0, abs=1e-3)   # soles on the floor at home


def test_relax_to_lowers_only_the_named_groups_down_to_their_floor(robot, collision):
    """A pair already closer than its safety distance gets that distance (minus 1e-7) as its new safety, but
    not less than its group's floor; pairs farther away and groups without a floor keep theirs."""
    model = robot.model
    kin = Kinematics(model).update(robot.home_q())
    shapes = [s.name for s in robot.shapes]
    floor_pairs = [(s, "floor") for s in shapes]
    damper = CollisionDamper(collision, [obstacle_avoidance(floor_pairs, DamperSettings(0.2, 0.3, 0.5)),
                                         obstacle_avoidance([(s, "box") for s in shapes], DamperSettings(0.2, 0.3, 0.5),
                                                            name="box")])
    nearest = damper.pair_minimum(kin)
    before = damper.safety.copy()
    damper.relax_to(kin, {"obstacle": 0.05})
    is_floor = damper.group_of == "obstacle"
    closer = is_floor & (nearest < before)
    assert closer.any() and (is_floor & ~closer).any()
    expected = np.minimum(np.maximum(nearest - 1e-7, 0.05), before)
    assert np.array_equal(damper.safety[closer], expected[closer])
    assert np.array_equal(damper.safety[~closer], before[~closer])
    assert damper.safety[closer].min() == 0.05          # the soles (at 0 m) stop at the floor


def test_configuration_limit_covers_composite_joints():
    """A ball joint as a composite of three revolute axes is a vector joint: its three coordinates get position
    limits (the free-flyer none), and the rows are its coordinates' rates."""
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    ball = pin.JointModelComposite(3)
    for axis in (pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ()):
        ball.addJoint(axis)
    shoulder = model.addJoint(root, ball, pin.SE3(np.eye(3), np.array([0.0, 0.2, 0.4])), "shoulder")
    model.addJoint(shoulder, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.3, 0.0])), "elbow")
    model.lowerPositionLimit = np.r_[np.full(7, -np.inf), -1.0, -0.5, -0.7, 0.0]
    model.upperPositionLimit = np.r_[np.full(7, np.inf), 1.0, 0.4, 0.7, 2.5]
    q_idx, v_idx, base = vector_joints(model)
    assert list(q_idx) == [7, 8, 9, 10] and list(v_idx) == [6, 7, 8, 9] and list(base) == [0, 1, 2, 3, 4, 5]
    q = pin.neutral(model)
    q[7:] = [0.2, -0.1, 0.3, 1.0]
    v = np.random.default_rng(4).normal(size=model.nv)
    constraint = ConfigurationLimit(model).compute_qp_inequalities(Kinematics(model).update(q), DT)
    rate = rate_along(model, lambda x: x[q_idx], q, v, 1e-6)
    assert np.abs(constraint.G @ v - np.concatenate([rate, -rate])).max() < 1e-6
    upper, lower = model.upperPositionLimit[7:], model.lowerPositionLimit[7:]
    assert np.allclose(constraint.h, np.r_[upper - q[7:], q[7:] - lower] / DT)
