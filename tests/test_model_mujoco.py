"""COMAN in MuJoCo: built from the same URDF, it must agree with Pinocchio/FCL and stand on its servos."""

import mujoco
import numpy as np
import pytest

from models import build_mujoco_scene

MM = 1e-3


@pytest.fixture(scope="module")
def scene(robot):
    return build_mujoco_scene(obstacle_size=(0.8, 1.2, 0.25), friction=0.5)


def test_scene_structure(scene, robot):
    m = scene.model
    assert scene.mass == pytest.approx(28.893, abs=0.001)
    assert scene.mass == pytest.approx(robot.mass, abs=1e-9)  # floor, obstacle and sites add nothing
    assert (m.nq, m.nv, m.nu) == (30, 29, 23)
    assert m.jnt_type[m.joint("root").id] == mujoco.mjtJoint.mjJNT_FREE
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep == pytest.approx(0.002)
    for name in robot.joint_names:
        act = m.actuator(name)
        assert m.actuator_trnid[act.id, 0] == m.joint(name).id
        assert act.forcerange.tolist() == [-50.0, 50.0] and m.actuator_forcelimited[act.id]
        i = robot.joint_names.index(name)
        assert m.jnt_range[m.joint(name).id].tolist() == [robot.lower[i], robot.upper[i]]
    assert {m.site(i).name for i in range(m.nsite)} >= {c.frame for c in robot.contact_links.values()}
    assert all(m.geom_friction[g, 0] == 0.5 for g in range(m.ngeom))


def test_obstacle_placement(scene):
    m = scene.model
    box = m.geom("obstacle")
    near_face = m.geom_pos[box.id][0] - m.geom_size[box.id][0]
    top = m.geom_pos[box.id][2] + m.geom_size[box.id][2]
    assert (near_face, m.geom_pos[box.id][1], top) == pytest.approx((0.0, 0.0, 0.25))
    assert 2 * m.geom_size[box.id] == pytest.approx([0.8, 1.2, 0.25])


def test_contact_frames_agree_with_pinocchio(scene, robot):
    rng = np.random.default_rng(7)
    frames = [c.frame for c in robot.contact_links.values()] + ["l_wrist", "r_wrist"]
    worst = 0.0
    for _ in range(200):
        q = robot.random_q(rng, base_pos=rng.uniform(-1, 1, 3))
        scene.set_qpos_from_pin(q)
        data = robot.forward(q)
        for f in frames:
            worst = max(worst, np.linalg.norm(scene.site_position(f) - robot.frame_position(data, f)))
        assert np.allclose(scene.pin_q_from_qpos(), q)
    assert worst <= 1e-6


def test_shapes_agree_with_pinocchio(scene, robot):
    """Every MuJoCo geom sits where the loader puts the FCL shape (capsule axis = local z in both)."""
    q = robot.random_q(np.random.default_rng(8))
    scene.set_qpos_from_pin(q)
    poses = robot.shape_poses(robot.forward(q))
    for shape in robot.shapes:
        g = scene.geom_index[shape.name]
        rot, pos = poses[shape.name]
        assert scene.data.geom_xpos[g] == pytest.approx(pos, abs=1e-9)
        assert scene.data.geom_xmat[g].reshape(3, 3)[:, 2] @ rot[:, 2] == pytest.approx(1.0, abs=1e-9)
        if shape.kind == "capsule":
            assert scene.model.geom_size[g][:2] == pytest.approx([shape.radius, shape.length / 2])


def test_fcl_distances_agree_with_mujoco(scene, robot):
    """Same capsules, two distance codes: MuJoCo's iterative one agrees to a few micrometres."""
    rng = np.random.default_rng(11)
    pairs = [("LElb", "RElb"), ("LForearm", "RForearm"), ("LElb", "LLowLeg"), ("LShy", "RShy"),
             ("LThighLowLeg", "RThighLowLeg"), ("LForearm", "LThighLowLeg")]
    compared = 0
    for _ in range(20):
        q = robot.random_q(rng)
        scene.set_qpos_from_pin(q)
        for d in robot.pair_distances(robot.forward(q), pairs):
            mj = scene.geom_distance(d.shape_a, d.shape_b, distmax=2.0)
            assert d.distance == pytest.approx(mj, abs=10e-6), (d.shape_a, d.shape_b)
            compared += 1
    assert compared == 120


def test_self_contacts_only_between_checked_pairs(scene, robot):
    """MuJoCo reports a self-contact exactly where FCL finds a checked pair overlapping, and never
    between other shapes (the zero posture, full of overlapping capsule fits, has none)."""
    m, d = scene.model, scene.data
    scene.set_qpos_from_pin(robot.q_from_joints((0, 0, 1.0)))  # in the air: no floor contact
    assert d.ncon == 0
    shape_of = {scene.geom_index[s.name]: s.name for s in robot.shapes}
    checked = {frozenset(p) for p in robot.self_collision_pairs}
    assert m.npair == len(checked) == 240
    rng = np.random.default_rng(5)
    seen = 0
    for _ in range(60):
        q = robot.random_q(rng, base_pos=(0, 0, 2.0))
        scene.set_qpos_from_pin(q)
        mj_pairs = {frozenset((shape_of[c.geom1], shape_of[c.geom2])) for c in d.contact[:d.ncon]}
        fcl_pairs = {frozenset((p.shape_a, p.shape_b)) for p in robot.pair_distances(robot.forward(q))
                     if p.distance < -0.5 * MM}
        assert mj_pairs <= checked
        assert fcl_pairs <= mj_pairs
        seen += len(fcl_pairs)
    assert seen >= 10


# the C7->C8 move of the sample's old plan at t = 143.3 s: right leg raised straight under the bent-over
# trunk, its shin 64 mm into the right upper arm
SHIN_IN_UPPER_ARM = {"LHipSag": -1.73, "LHipLat": 0.379, "LHipYaw": -0.873, "LKneeSag": 1.905, "LAnkLat": 0.611,
                     "LAnkSag": -1.188, "RHipSag": -1.917, "RHipLat": -0.122, "RHipYaw": -0.478, "RKneeSag": -0.171,
                     "RAnkLat": 0.598, "RAnkSag": -0.866, "WaistLat": -0.524, "WaistSag": 0.841, "WaistYaw": 1.019,
                     "LShSag": -1.394, "LShLat": -0.013, "LShYaw": -0.321, "LElbj": -2.356, "RShSag": -1.514,
                     "RShLat": -0.016, "RShYaw": 0.212, "RElbj": -2.275}


def test_shin_into_upper_arm_is_an_unplanned_self_contact(robot):
    """The sim model sees a shin pressed into an upper arm as a self-contact with force on both shapes (what
    validate's unplanned-contact criterion reads); a robot standing at home has none."""
    from stages.validate.criteria import strongest_self_contact
    from stages.validate.simulate import ContactReader
    scene = build_mujoco_scene(obstacle_size=None, robot=robot)
    reader = ContactReader(scene, None)
    names = reader.shape_names
    scene.set_qpos_from_pin(robot.q_from_joints((0, 0, 1.5), (1, 0, 0, 0), SHIN_IN_UPPER_ARM))
    force = reader.self_forces([reader.snapshot()])
    touching = {names[s] for s in np.flatnonzero(force[0] > 0)}
    assert {"RShy", "RLowLeg"} <= touching
    assert force[0, names.index("RShy")] > 5.0  # above validate.unplanned_force_max_n
    peak, sample, shapes = strongest_self_contact(force)
    assert sample == 0 and peak > 5.0 and {"RShy", "RLowLeg"} <= {names[s] for s in shapes}

    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    snapshots = []
    for _ in range(50):
        scene.step(10)
        snapshots.append(reader.snapshot())
    assert reader.self_forces(snapshots).max() == 0.0
    assert strongest_self_contact(reader.self_forces(snapshots)) == (0.0, -1, [])
    assert reader.read().force.sum() > 200.0  # standing: its weight is on the floor


def test_standing_on_servos_for_3_s(robot):
    scene = build_mujoco_scene(obstacle_size=None)
    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    z0 = scene.data.qpos[2]
    scene.step(int(round(3.0 / scene.model.opt.timestep)))
    up = scene.data.xmat[scene.model.body("DWYTorso").id].reshape(3, 3)[:, 2]
    assert abs(scene.data.qpos[2] - z0) <= 20 * MM
    assert np.degrees(np.arccos(np.clip(up[2], -1, 1))) <= 5.0
    # both soles still on the floor, flat
    for sole in ("l_sole", "r_sole"):
        assert abs(scene.site_position(sole)[2]) <= 5 * MM
