"""The IK core (stages/ik): Jacobians against finite differences, the QP cascade, weights, limits, dampers."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stages.ik import (ClarabelQP, CollisionModel, ComTask, ConfigurationLimit, DamperSettings, DaqpQP, FallbackQP,
                       FrameTask, HeadingTask, Kinematics, NormalAlignmentTask, PointTask, PostureTask, QPResult,
                       RelativeFrameTask, RelativePointTask, VelocityLimit, box_obstacle, floor_obstacle,
                       level_rows, robot_damper, robot_shapes, step, task_errors)


def random_q(robot, seed):
    """A random configuration well inside the joint limits, base somewhere near the origin."""
    rng = np.random.default_rng(seed)
    q = robot.random_q(rng, base_pos=rng.uniform(-0.3, 0.3, 3), margin=0.2)
    return q


def finite_difference(model, error_fn, q, step=1e-6):
    """Central differences of error_fn along every tangent direction, perturbing with pin.integrate."""
    columns = []
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = step
        plus = error_fn(pin.integrate(model, q, dv))
        minus = error_fn(pin.integrate(model, q, -dv))
        columns.append((plus - minus) / (2 * step))
    return np.array(columns).T


def check_task_jacobian(robot, task, seeds=(1, 2, 3), tol=1e-5):
    kin = Kinematics(robot.model)
    for seed in seeds:
        q = random_q(robot, seed)
        _, jac = task.error_and_jacobian(kin.update(q))
        numeric = finite_difference(robot.model, lambda x: task.error(Kinematics(robot.model).update(x)), q)
        assert np.abs(jac - numeric).max() < tol, f"{task.name}: {np.abs(jac - numeric).max():.2e}"


def some_pose(rotation_seed=0, translation=(0.1, 0.2, 0.5)):
    rng = np.random.default_rng(rotation_seed)
    return pin.SE3(pin.exp3(rng.normal(size=3)), np.array(translation))


# -- Jacobians -------------------------------------------------------------------------------------------------


def test_frame_task_jacobian(robot):
    check_task_jacobian(robot, FrameTask("LFoot", frame_id=robot.frame_id("l_sole"), target=some_pose()))


def test_relative_frame_task_jacobian(robot):
    task = RelativeFrameTask("RHand in LFoot", frame_id=robot.frame_id("r_hand"),
                             reference_id=robot.frame_id("l_sole"), target=some_pose(3))
    check_task_jacobian(robot, task)


def test_point_task_jacobian(robot):
    task = PointTask("LHand", frame_id=robot.frame_id("l_hand"), target=np.array([0.3, 0.1, 0.2]),
                     offset=np.array([0.01, -0.02, 0.03]))
    check_task_jacobian(robot, task)


def test_relative_point_task_jacobian(robot):
    task = RelativePointTask("LKnee in RFoot", frame_id=robot.frame_id("l_knee"),
                             reference_id=robot.frame_id("r_sole"), target=np.array([0.2, 0.1, 0.3]))
    check_task_jacobian(robot, task)


def test_normal_alignment_task_jacobian(robot):
    task = NormalAlignmentTask("sole flat", frame_id=robot.frame_id("r_sole"), axis=np.array([0.0, 0.0, 1.0]),
                               target_direction=np.array([0.1, -0.2, 1.0]))
    check_task_jacobian(robot, task)


def test_heading_task_jacobian(robot):
    frame = robot.frame_id("l_knee")
    check_task_jacobian(robot, HeadingTask("shin heading", frame_id=frame, axis=np.array([1.0, 0.0, 0.0]),
                                           normal=np.array([0.0, 0.0, 1.0]), target_heading=np.array([-1.0, 0.3, 0.0])))
    check_task_jacobian(robot, HeadingTask("across", frame_id=frame, axis=np.array([0.0, 1.0, 0.0]),
                                           normal=np.array([0.3, 0.0, 1.0]) / np.hypot(0.3, 1.0),
                                           target_heading=np.array([0.0, 1.0, 0.0])))


def test_heading_task_sees_only_the_turn_about_the_normal(robot):
    """A shin lying on a surface: turning it 0.3 rad about the surface normal is an error of sin 0.3; rolling it about
    its own axis or pitching it (by 0.4 rad) leaves the heading, and the error, unchanged."""
    frame = robot.frame_id("l_knee")
    kin = Kinematics(robot.model)
    q = robot.home_q()
    base = kin.update(q).frame_pose(frame).rotation
    axis = np.array([1.0, 0.0, 0.0])  # the shin's length in the knee frame
    normal = base[:, 2]  # the surface the shin would lie on: normal to the frame's z (the shin front's normal)
    start = base @ axis
    start_heading = start - (start @ normal) * normal
    task = HeadingTask("h", frame_id=frame, axis=axis, normal=normal, target_heading=start_heading)
    assert abs(task.error(kin)[0]) < 1e-12

    def error_after(rotation_world):
        q2 = q.copy()  # turn the whole robot about the knee frame's origin: the frame rotates by rotation_world
        pose = kin.update(q).frame_pose(frame)
        base_pose = pin.XYZQUATToSE3(q[:7])
        moved = pin.SE3(rotation_world, pose.translation - rotation_world @ pose.translation) * base_pose
        q2[:7] = pin.SE3ToXYZQUAT(moved)
        return task.error(Kinematics(robot.model).update(q2))[0]

    assert error_after(pin.exp3(0.3 * normal)) == pytest.approx(np.sin(0.3), abs=1e-9)
    assert error_after(pin.exp3(-0.3 * normal)) == pytest.approx(-np.sin(0.3), abs=1e-9)
    horizontal = start_heading / np.linalg.norm(start_heading)
    assert error_after(pin.exp3(0.4 * horizontal)) == pytest.approx(0.0, abs=1e-9)            # roll about the shin
    assert error_after(pin.exp3(0.4 * np.cross(normal, horizontal))) == pytest.approx(0.0, abs=1e-9)  # pitch


def test_com_task_jacobian(robot):
    check_task_jacobian(robot, ComTask("com", target=np.array([0.0, 0.0, 0.5])))


def test_posture_task_jacobian(robot):
    check_task_jacobian(robot, PostureTask("posture", q_hint=robot.home_q()))


@pytest.fixture(scope="module")
def collision(robot):
    shapes = robot_shapes(robot.shapes)
    obstacles = [floor_obstacle("floor", 0.0), box_obstacle("box", (0.8, 1.2, 0.25), (0.4, 0.0, 0.125))]
    return CollisionModel(shapes, obstacles, robot.self_collision_pairs)


def test_closed_form_distances_equal_fcl(robot, collision):
    """Capsule pairs and shape-floor pairs use closed forms; FCL must agree on distance and points."""
    kin = Kinematics(robot.model)
    floor_pairs = [(s.name, "floor") for s in robot.shapes]
    checked = 0
    for seed in range(5):
        collision.place(kin.update(random_q(robot, seed) + np.r_[0, 0, 0.6, np.zeros(27)]))
        for pairs in (collision.self_pairs, floor_pairs):
            fast = collision.plan(pairs).evaluate()
            reference = collision.fcl_distances(pairs) if pairs is collision.self_pairs else None
            if reference is None:  # FCL reference for the floor: a thick box whose top is z = 0
                box_model = CollisionModel(robot_shapes(robot.shapes), [box_obstacle("floor", (50, 50, 2), (0, 0, -1))],
                                           obstacle_pairs=floor_pairs)
                box_model.place(kin)
                reference = box_model.fcl_distances(floor_pairs)
            by_pair = {p: k for k, p in enumerate(reference.pairs)}
            nearest = {}  # a half-space pair gives one row per support point: keep the nearest
            for k, pair in enumerate(fast.pairs):
                if pair not in nearest or fast.distance[k] < fast.distance[nearest[pair]]:
                    nearest[pair] = k
            for pair, k in nearest.items():
                r = by_pair[pair]
                if reference.distance[r] < 0:
                    continue  # overlapping: both report a depth, their witness points may differ
                # FCL's GJK stops within tens of micrometres (relative 3e-4 at large distances) for
                # capsules; the closed form is exact (see the sampling test below)
                tolerance = 5e-5 + 3e-4 * reference.distance[r]
                assert abs(fast.distance[k] - reference.distance[r]) < tolerance, pair
                if fast.distance[k] > 1e-3 and pairs is collision.self_pairs:
                    gap_fast = fast.point_first[k] - fast.point_second[k]
                    assert abs(np.linalg.norm(gap_fast) - fast.distance[k]) < 1e-6
                checked += 1
    assert checked > 100


def test_broad_phase_drops_only_pairs_beyond_their_influence(robot, collision):
    """With an influence distance, every pair (self and obstacle) closer than it is still evaluated exactly,
    every pair left out is farther than it, and most of the 240 self pairs are left out."""
    kin = Kinematics(robot.model)
    pairs = collision.self_pairs + collision.obstacle_pairs
    plan = collision.plan(pairs)
    influence = np.where(np.arange(len(pairs)) < len(collision.self_pairs), 0.05, 0.03)
    dropped = 0
    for seed in range(8):
        collision.place(kin.update(random_q(robot, seed) + np.r_[0, 0, 0.6, np.zeros(27)]))
        exact, culled = plan.evaluate(), plan.evaluate(influence)
        nearest = np.full(len(pairs), np.inf)
        np.minimum.at(nearest, exact.index, exact.distance)
        kept = np.zeros(len(pairs), bool)
        kept[culled.index] = True
        assert np.all(nearest[~kept] >= influence[~kept])
        rows = exact.subset(np.isin(exact.index, culled.index))
        assert rows.pairs == culled.pairs and rows.distance == pytest.approx(culled.distance, abs=1e-12)
        assert np.all(plan.bounds() <= np.maximum(nearest, 0.0) + 1e-9)  # a bound never exceeds a clearance
        dropped += int((~kept[:len(collision.self_pairs)]).sum())
    assert len(collision.self_pairs) == 240 and dropped > 0.8 * 8 * 240


def test_segment_distance_is_the_true_minimum():
    """The vectorised segment-segment closest points against dense sampling, parallel cases included."""
    from stages.ik.collision import _segment_closest
    rng = np.random.default_rng(0)
    samples = np.linspace(0.0, 1.0, 401)
    for trial in range(60):
        a0, a1, b0, b1 = (rng.normal(size=(1, 3)) for _ in range(4))
        if trial % 3 == 0:
            b1 = b0 + (a1 - a0) * 0.5
        ca, cb = _segment_closest(a0, a1, b0, b1)
        closest = np.linalg.norm(ca - cb)
        A = a0 + samples[:, None] * (a1 - a0)
        B = b0 + samples[:, None] * (b1 - b0)
        sampled = np.min(np.linalg.norm(A[:, None] - B[None], axis=2))
        assert sampled - 1e-2 < closest <= sampled + 1e-12


def test_support_points_against_the_obstacle_box(robot, collision):
    """Capsules and soles against the obstacle box: FCL's nearest pair plus one closed-form row per support
    point (capsule end sphere, box corner).  Every row is the exact distance of its point (FCL on a sphere
    there agrees), and the nearest row is the shape's distance: a sole turned about FCL's witness point
    cannot sink its far corner unseen."""
    import fcl
    from stages.ik.collision import _REQUEST
    kin = Kinematics(robot.model)
    box = collision.obstacles["box"]
    pairs = [(s.name, "box") for s in robot.shapes]
    checked = 0
    for seed in range(6):
        q = random_q(robot, seed) + np.r_[0.25, 0, 0.4, np.zeros(27)]
        collision.place(kin.update(q))
        rows = collision.plan(pairs).evaluate()
        reference = collision.fcl_distances(pairs)
        for pair in pairs:
            mine = [k for k, p in enumerate(rows.pairs) if p == pair]
            fcl_row = reference.distance[reference.pairs.index(pair)]
            assert len(mine) == 1 + len(collision._support[collision.index[pair[0]]])
            if fcl_row > 0:
                # FCL's GJK is precise to about 1e-4 m for capsules and boxes against a box
                assert min(rows.distance[mine]) == pytest.approx(fcl_row, abs=2e-4)
            radius = collision._radii[collision.index[pair[0]]]
            for k in mine[1:]:
                centre = rows.point_first[k] + radius * rows.normal[k]
                sphere = fcl.CollisionObject(fcl.Sphere(max(radius, 1e-6)), fcl.Transform(centre))
                exact = fcl.distance(sphere, box.fcl_object, _REQUEST, fcl.DistanceResult())
                if exact > 0:  # FCL's GJK: tens of micrometres, relative 3e-4 at large distances
                    assert rows.distance[k] == pytest.approx(exact + max(radius, 1e-6) - radius,
                                                             abs=2e-5 + 3e-4 * exact)
                    checked += 1
    assert checked > 100


def test_collision_distance_gradient(robot, collision):
    """n . (J_p1 - J_p2) is the derivative of the signed distance: capsule pairs (closed form), box pairs
    (FCL) and robot-obstacle pairs (floor closed form, obstacle box through FCL)."""
    kin = Kinematics(robot.model)
    pairs = [("LElb", "RElb"), ("LForearm", "RLowLeg"), ("LFoot", "RFoot"), ("RLowLeg", "LFoot"),
             ("LForearm", "box"), ("RLowLeg", "floor"), ("RFoot", "floor")]
    plan = collision.plan(pairs)

    def distances(q):
        collision.place(Kinematics(robot.model).update(q))
        return plan.evaluate().distance

    for seed in (15, 24, 25):  # configurations where every pair is separated
        q = random_q(robot, seed) + np.r_[0.1, 0, 0.3, np.zeros(27)]
        collision.place(kin.update(q))
        d = plan.evaluate()
        assert np.all(d.distance > 0.005), "the test wants separated shapes"
        analytic = collision.distance_jacobians(kin, d)
        # FCL's iterative distance is only precise to about 1e-6 m: a step of 1e-4 keeps its noise small
        numeric = finite_difference(robot.model, distances, q, step=1e-4)
        error = np.abs(analytic - numeric).max(axis=1)
        assert error.max() < 2e-3, dict(zip(d.pairs, error))


# -- the cascade ------------------------------------------------------------------------------------------------


def wide_limits(model):
    """Limits that never bind (so a single step can be compared with a closed-form least-squares solution)."""
    return [ConfigurationLimit(model, lower=np.full(model.nq, -1e9), upper=np.full(model.nq, 1e9)),
            VelocityLimit(model, velocity_limit=np.full(model.nv, 1e6), base_velocity_limit=1e6)]


def default_limits(model, damper=None):
    return [ConfigurationLimit(model), VelocityLimit(model)] + ([damper] if damper is not None else [])


def iterate(model, levels, limits, q0, max_iterations, dt=0.05, step_tolerance=1e-5):
    """The caller's loop around stages.ik.step: step, integrate, clip the position limits, stop at a fixed
    point (the largest joint step below step_tolerance) or when the first level fails."""
    kin, joints = Kinematics(model), limits[0]
    q, exact = np.array(q0, float), False
    for _ in range(max_iterations):
        result = step(kin.update(q), levels, limits, dt, first_level_exact=exact)
        if result.failed_level == 0:
            break
        exact = result.first_level_exact
        q = joints.clip(pin.integrate(model, q, result.v * dt))
        if np.max(np.abs(result.v)) * dt < step_tolerance:
            break
    return q


def constrained_least_squares(A, b, damping, C=None, d=None):
    """argmin |A v - b|^2 + damping |v|^2  s.t.  C v = d, by the KKT system (numpy)."""
    n = A.shape[1]
    H = A.T @ A + damping * np.eye(n)
    if C is None:
        return np.linalg.solve(H, A.T @ b)
    C_indep, d_indep = _independent(C, d)
    K = np.block([[H, C_indep.T], [C_indep, np.zeros((len(C_indep), len(C_indep)))]])
    return np.linalg.solve(K, np.concatenate([A.T @ b, d_indep]))[:n]


def _independent(C, d):
    U, S, Vt = np.linalg.svd(C, full_matrices=False)
    keep = S > 1e-9 * S[0]
    return Vt[keep], U[:, keep].T @ d / S[keep]


@pytest.mark.parametrize("backend", ["daqp", "clarabel"])
def test_two_levels_with_conflicting_tasks(robot, backend):
    """Level 1: the left hand's point to A.  Level 2: the left hand's full pose at B (conflicts in position),
    the CoM and a light posture term.  Level 1 is met exactly; level 2 is the best compromise in level 1's
    null space, checked against the KKT solution of the equality-constrained least squares."""
    model = robot.model
    q = robot.home_q()
    kin = Kinematics(model).update(q)
    hand = robot.frame_id("l_hand")
    here = kin.frame_pose(hand)
    level1 = [PointTask("hand point", frame_id=hand, target=here.translation + [0.05, 0.0, 0.03], gain=1.0)]
    level2 = [FrameTask("hand pose", frame_id=hand, target=pin.SE3(here.rotation, here.translation + [-0.04, 0.02, 0.0]),
                        gain=1.0),
              ComTask("com", target=kin.com() + [0.02, 0.0, 0.0], gain=1.0, weight=0.5),
              # a light posture term makes level 2's optimum unique, so that an interior-point
              # solver's answer is defined to 1e-6 and not only its cost
              PostureTask("posture", q_hint=q, gain=1.0, weight=0.01)]
    damping = 1e-10
    result = step(kin, [level1, level2], wide_limits(model), 1.0, damping, backend)
    A1, b1 = level_rows(kin, level1, 1.0)
    A2, b2 = level_rows(kin, level2, 1.0)
    assert np.abs(A1 @ result.v - b1).max() < 1e-6                  # level 1 satisfied
    v1 = constrained_least_squares(A1, b1, damping)
    expected = constrained_least_squares(A2, b2, damping, A1, A1 @ v1)
    assert np.abs(result.v - expected).max() < 1e-6 * max(1.0, np.abs(expected).max())
    assert result.level_residuals[1] > 0.01                           # the conflict is real: level 2 not met


@pytest.mark.parametrize("weights", [(1.0, 1.0), (1.0, 0.1), (0.2, 3.0)])
def test_weights_inside_a_level_are_weighted_least_squares(robot, weights):
    """Two point tasks on the same point with different targets: J v = (w1 r1 + w2 r2) / (w1 + w2)."""
    model = robot.model
    q = robot.home_q()
    kin = Kinematics(model).update(q)
    elbow = robot.frame_id("l_elbow")
    start = kin.frame_pose(elbow).translation
    w1, w2 = weights
    tasks = [PointTask("a", frame_id=elbow, target=start + [0.04, 0, 0], gain=1.0, weight=w1),
             PointTask("b", frame_id=elbow, target=start + [0, 0.02, -0.03], gain=1.0, weight=w2)]
    v = step(kin, [tasks], wide_limits(model), 1.0, 1e-12).v
    _, J = tasks[0].error_and_jacobian(kin)
    r1, r2 = -tasks[0].error(kin), -tasks[1].error(kin)
    assert np.abs(J @ v - (w1 * r1 + w2 * r2) / (w1 + w2)).max() < 1e-6


def test_joint_limits_never_violated(robot):
    """A posture hint beyond the limits and a far hand target: every iterate stays within the limits."""
    model = robot.model
    q = robot.home_q()
    hint = q.copy()
    for name in ("LKneeSag", "LElbj", "WaistSag", "RShLat"):
        k = robot.q_index[name]
        hint[k] = robot.upper[robot.joint_names.index(name)] + 0.5
    hand = robot.frame_id("r_hand")
    tasks = [[PointTask("reach", frame_id=hand, target=np.array([0.6, -0.6, 1.2]))],
             [PostureTask("hint", q_hint=hint, gain=0.5)]]
    limits = default_limits(model)
    kin = Kinematics(model)
    lower, upper = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    at_limit = 0
    for _ in range(60):
        q = limits[0].clip(pin.integrate(model, q, step(kin.update(q), tasks, limits, 0.05).v * 0.05))
        assert np.all(q[7:] >= lower - 1e-9) and np.all(q[7:] <= upper + 1e-9)
        at_limit = max(at_limit, int(np.sum(np.isclose(q[7:], upper, atol=1e-6))))
    assert at_limit >= 3  # the hint really pushed joints onto their limits


def test_velocity_damper_keeps_a_pair_apart(robot, collision):
    """The left hand is pulled onto the right hand (a point task relative to the right hand): without the
    damper the forearms collide, with it they stop at the safety distance."""
    model = robot.model
    q0 = robot.home_q()
    kin = Kinematics(model).update(q0)
    settings = DamperSettings(influence_distance=0.05, safety_distance=0.01, gain=0.5)
    forearms = CollisionModel(robot_shapes(robot.shapes), [], [("LForearm", "RForearm")])
    results = {}
    for name, damper in (("free", None), ("damped", robot_damper(forearms, settings, settings))):
        feet = [FrameTask(f, frame_id=robot.frame_id(f), target=kin.frame_pose(robot.frame_id(f)).copy())
                for f in ("l_sole", "r_sole")]
        together = RelativePointTask("hands together", frame_id=robot.frame_id("l_hand"),
                                     reference_id=robot.frame_id("r_hand"), target=np.zeros(3))
        tasks = [feet, [together],
                 [PostureTask("posture", q_hint=q0, gain=0.1)]]
        results[name] = iterate(model, tasks, default_limits(model, damper), q0, 150)
    forearms.place(kin.update(results["free"]))
    assert forearms.self_distances().distance[0] < 0.0      # the task alone drives them into each other
    forearms.place(kin.update(results["damped"]))
    assert forearms.self_distances().distance[0] > 0.01 - 2e-4


def test_contact_shape_may_touch_but_not_sink(robot, collision):
    """A sole pushed 3 cm below the floor stops within the allowed 5 mm penetration."""
    model = robot.model
    q0 = robot.home_q()
    kin = Kinematics(model).update(q0)
    sole = robot.frame_id("l_sole")
    target = kin.frame_pose(sole).copy()
    target.translation = target.translation - [0, 0, 0.03]
    floor_only = CollisionModel(robot_shapes(robot.shapes), [floor_obstacle()], [],
                                obstacle_pairs=[("LFoot", "floor"), ("RFoot", "floor")])
    damper = robot_damper(floor_only, contact_pairs=[("LFoot", "floor"), ("RFoot", "floor")],
                          allowed_penetration=0.005, contact_gain=0.5)
    tasks = [[FrameTask("sink", frame_id=sole, target=target)], [PostureTask("posture", q_hint=q0)]]
    q = iterate(model, tasks, default_limits(model, damper), q0, 100)
    depth = -damper.distances(kin.update(q))["contact"].minimum()
    assert 0.004 < depth < 0.005 + 1e-4
    assert task_errors(kin, tasks)["sink"] > 0.02


def test_backends_agree_on_random_problems():
    """DAQP and Clarabel give the same QP solution (<= 1e-6) on random bounded, constrained, stacked problems."""
    rng = np.random.default_rng(7)
    daqp_qp, clarabel_qp = DaqpQP(), ClarabelQP()
    for trial in range(20):
        n = 29
        J = rng.normal(size=(18, n))
        H = J.T @ J + 1e-3 * np.eye(n)
        f = rng.normal(size=n) * 3
        lb, ub = -rng.uniform(0.2, 1.0, n), rng.uniform(0.2, 1.0, n)
        G = rng.normal(size=(12, n))
        h = rng.uniform(0.0, 0.5, 12)
        A = rng.normal(size=(6, n)) if trial % 2 else None
        b = A @ rng.uniform(-0.05, 0.05, n) if A is not None else None   # feasible: a point inside the bounds
        x1 = daqp_qp.solve(H, f, lb, ub, G, h, A, b)
        x2 = clarabel_qp.solve(H, f, lb, ub, G, h, A, b)
        assert x1.ok and x2.ok, (x1.status, x2.status)
        assert np.abs(x1.x - x2.x).max() < 1e-6


def test_backends_agree_on_a_coman_cascade(robot, collision):
    """One full cascade step with dampers active: the same velocity from both backends."""
    model = robot.model
    q0 = robot.home_q(x=-0.22)
    kin = Kinematics(model).update(q0)
    settings = DamperSettings(0.2, 0.01, 0.5)   # wide influence: every nearby pair gives a row
    levels = stance_levels(robot, kin, q0)
    steps = {}
    for backend in ("daqp", "clarabel"):
        damper = robot_damper(collision, settings, settings, contact_pairs=[("LFoot", "floor"), ("RFoot", "floor")])
        steps[backend] = step(kin, levels, default_limits(model, damper), 0.05, solver=backend)
    # Clarabel's interior point stops at a relative accuracy of about 1.5e-5 on this 3-level stack (the
    # shapes near the obstacle box give nearly parallel rows: FCL's nearest pair and their support points)
    assert np.abs(steps["daqp"].v - steps["clarabel"].v).max() < 5e-5 * np.abs(steps["daqp"].v).max()
    assert np.allclose(steps["daqp"].level_residuals, steps["clarabel"].level_residuals, rtol=1e-6, atol=1e-8)


def stance_levels(robot, kin, q_hint):
    feet = [FrameTask(n, frame_id=robot.frame_id(f), target=kin.frame_pose(robot.frame_id(f)).copy())
            for n, f in (("LFoot", "l_sole"), ("RFoot", "r_sole"))]
    hands = [PointTask("LHand", frame_id=robot.frame_id("l_hand"), target=np.array([0.05, 0.12, 0.25])),
             PointTask("RHand", frame_id=robot.frame_id("r_hand"), target=np.array([0.05, -0.12, 0.25]))]
    return [feet, hands, [PostureTask("posture", q_hint=q_hint, gain=0.1)]]


@pytest.mark.parametrize("backend", ["daqp", "clarabel"])
def test_levels_sharing_directions(robot, backend):
    """The same hand task at levels 1 and 2 makes the equalities of level 3 linearly dependent; the
    cascade still solves every level (no level reported failed) and keeps level 1 exact."""
    model = robot.model
    q = robot.home_q()
    kin = Kinematics(model).update(q)
    hand = robot.frame_id("l_hand")
    reach = PointTask("reach", frame_id=hand, target=kin.frame_pose(hand).translation + [0.03, 0.0, 0.02], gain=1.0)
    levels = [[reach], [reach, ComTask("com", target=kin.com() + [0.01, 0, 0], gain=1.0)],
              [PostureTask("posture", q_hint=q, gain=1.0)]]
    result = step(kin, levels, wide_limits(model), 1.0, solver=backend)
    assert result.failed_level is None, result.status
    A1, b1 = level_rows(kin, levels[0], 1.0)
    assert np.abs(A1 @ result.v - b1).max() < 1e-6


def test_exact_first_level_shortcut_gives_the_cascade_solution(robot, collision):
    """After a step that met level 1 exactly, the next step holds it as an equality inside level 2's QP:
    the velocity is the strict cascade's (same configuration, dampers active)."""
    model = robot.model
    q0 = robot.home_q(x=-0.22)
    kin = Kinematics(model).update(q0)
    levels = stance_levels(robot, kin, q0)
    settings = DamperSettings(0.2, 0.01, 0.5)
    limits = default_limits(model, robot_damper(collision, settings, settings,
                                                contact_pairs=[("LFoot", "floor"), ("RFoot", "floor")]))
    strict = step(kin, levels, limits, 0.05)
    assert strict.first_level_exact                    # the soles were held exactly
    shortcut = step(kin, levels, limits, 0.05, first_level_exact=True)
    assert np.abs(shortcut.v - strict.v).max() < 1e-6 * max(1.0, np.abs(strict.v).max())
    assert shortcut.level_residuals[0] < 1e-6
    assert shortcut.first_level_exact


class FailingQP:
    name = "failing"

    def solve(self, *args):
        return QPResult(None, False, "failing: always")


def test_fallback_backend_asks_the_next_one_when_one_fails(robot):
    """FallbackQP composes backends: a failing first one is replaced by the second's solution; when all fail,
    the step reports the first level failed and keeps v = 0."""
    model = robot.model
    q = robot.home_q()
    kin = Kinematics(model).update(q)
    levels = stance_levels(robot, kin, q)
    alone = step(kin, levels, default_limits(model), 0.05, solver=DaqpQP())
    rescued = step(kin, levels, default_limits(model), 0.05, solver=FallbackQP([FailingQP(), DaqpQP()]))
    assert rescued.failed_level is None and np.array_equal(rescued.v, alone.v)
    failed = step(kin, levels, default_limits(model), 0.05, solver=FallbackQP([FailingQP(), FailingQP()]))
    assert failed.failed_level == 0 and not failed.v.any() and "failing" in failed.status


def test_large_gram_matrices_are_summed_in_blocks():
    from stages.ik.solver import GRAM_BLOCK, gram
    rng = np.random.default_rng(3)
    small, large = rng.normal(size=(40, 29)), rng.normal(size=(200, 72))
    assert 200 * 72 * 72 > GRAM_BLOCK
    assert np.array_equal(gram(small), small.T @ small)             # one block at robot sizes: the same bits
    assert np.allclose(gram(large), large.T @ large, rtol=0, atol=1e-11)


def test_soft_rows_give_a_solution_where_hard_rows_are_infeasible():
    """x0 <= -1 and -x0 <= -1 cannot both hold: hard DAQP fails, with soft rows it returns a compromise."""
    H, f = np.eye(2), np.zeros(2)
    lb, ub = np.full(2, -10.0), np.full(2, 10.0)
    G, h = np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0])
    assert not DaqpQP().solve(H, f, lb, ub, G, h).ok
    soft = DaqpQP(soft_rows=True).solve(H, f, lb, ub, G, h)
    assert soft.ok and abs(soft.x[0]) <= 1.0 + 1e-9
