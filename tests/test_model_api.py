"""The model API's edges: the CLI summary, bad model files, velocities across engines."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from mcplan.cli import main
from mcplan.errors import ConfigError, InputError
from models import build_mujoco_scene, load_robot
from models.robot import CONTACTS_PATH, URDF_PATH


def test_model_command_prints_both_engines(capsys):
    assert main(["model", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "nq 30, nv 29, 23 joints, mass 28.893 kg" in out
    assert out.count("mass 28.893 kg") == 2
    assert "collision shapes: 26 (24 capsules, 2 foot boxes); 325 shape pairs" in out
    assert "245 pairs more than 3 joints apart, 5 excluded" in out
    assert "self-collision pairs checked: 240" in out
    assert "l_knee" in out and "standing 0.2 s" in out


def test_model_command_rejects_unknown_parameter(capsys):
    assert main(["model", "--set", "model.no_such_gain=1"]) == 2
    assert "unknown parameter 'model.no_such_gain'" in capsys.readouterr().err


def test_missing_or_broken_urdf_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_robot(urdf_path=tmp_path / "none.urdf")
    broken = tmp_path / "broken.urdf"
    broken.write_text(URDF_PATH.read_text()[:5000])
    with pytest.raises(InputError, match="invalid URDF XML"):
        load_robot(urdf_path=broken)


def test_contact_file_naming_an_unknown_frame_is_a_config_error(tmp_path):
    bad = tmp_path / "contacts.yaml"
    bad.write_text(CONTACTS_PATH.read_text().replace("frame: l_knee", "frame: l_kneecap"))
    with pytest.raises(ConfigError, match="no frame 'l_kneecap'"):
        load_robot(contacts_path=bad)


def test_parameters_reach_the_scene():
    robot = load_robot()
    params = dict(robot.params, servo_kp=250.0, friction=0.8, timestep=0.001)
    scene = build_mujoco_scene(robot=load_robot(params), obstacle_size=None)
    m = scene.model
    assert m.opt.timestep == 0.001 and m.geom_friction[0, 0] == 0.8
    assert m.actuator_gainprm[0, 0] == 250.0 and m.actuator_biasprm[0, 1] == -250.0
    assert "obstacle" not in {m.geom(i).name for i in range(m.ngeom)}


def test_velocities_map_between_engines():
    """A Pinocchio (q, v) set in MuJoCo gives the same contact-point velocities."""
    robot = load_robot()
    scene = build_mujoco_scene(robot=robot)
    rng = np.random.default_rng(4)
    data = robot.create_data()
    for _ in range(10):
        q = robot.random_q(rng)
        v = rng.normal(size=robot.model.nv)
        scene.set_qpos_from_pin(q, v)
        pin.forwardKinematics(robot.model, data, q, v)
        pin.updateFramePlacements(robot.model, data)
        for c in robot.contact_links.values():
            expected = pin.getFrameVelocity(robot.model, data, c.frame_id, pin.LOCAL_WORLD_ALIGNED).linear
            vel = np.zeros(6)  # angular, linear (world)
            mujoco.mj_objectVelocity(scene.model, scene.data, mujoco.mjtObj.mjOBJ_SITE,
                                     scene.model.site(c.frame).id, vel, 0)
            assert vel[3:] == pytest.approx(expected, abs=1e-9)


def test_contact_file_missing_a_section_is_a_config_error(tmp_path):
    bad = tmp_path / "contacts.yaml"
    bad.write_text(CONTACTS_PATH.read_text().replace("symmetric_pairs:", "symmetric_pair:"))
    with pytest.raises(ConfigError, match="malformed contact description"):
        load_robot(contacts_path=bad)


def test_undocumented_or_stale_self_collision_exclusion_is_a_config_error(tmp_path):
    """The documented exclusions must be exactly what the rule excludes, in both directions."""
    text = CONTACTS_PATH.read_text()
    entry = next(line for line in text.splitlines() if "[LHipMot, LForearm]" in line)
    undocumented = tmp_path / "undocumented.yaml"
    undocumented.write_text(text.replace(entry + "\n", ""))
    with pytest.raises(ConfigError, match=r"\['LForearm', 'LHipMot'\] is 1.8 mm apart at the zero posture"):
        load_robot(contacts_path=undocumented)
    stale = tmp_path / "stale.yaml"
    stale.write_text(text.replace("zero_posture_clearance_m: 0.01", "zero_posture_clearance_m: 0.005"))
    with pytest.raises(ConfigError, match=r"excluded_pairs \['LThighUpLeg', 'RThighUpLeg'\] is not excluded"):
        load_robot(contacts_path=stale)
