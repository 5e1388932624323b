"""The validate stage on hand-made plans: COMAN standing (pass), a planned hand contact that is never
made, a contact left out of the plan, and a posture that falls (fail, naming the criterion)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from helpers import handmade
from mcplan import cli
from mcplan.artifacts import parquet_metadata, sha256_file, write_json_atomic
from mcplan.config import load_config
from mcplan.errors import InputError
from mcplan.mcap_io import read_messages, summarize_mcap
from schemas import BASE_COLUMNS, LINKS
from schemas.transitions import SURFACES
from schemas.validate import (CRITERIA, FORCE_COLUMNS, FRICTION_COLUMNS, SIM_METRICS, SLIDE_COLUMNS,
                              TOPIC_CONTACTS, TOPIC_JOINTS, TOPIC_SCENE, TOPIC_TRANSFORMS, TRACK_COLUMNS)
from stages.runner import run_stage
from stages.validate.plan_input import load_plan

COMAN_WEIGHT_N = 28.893 * 9.81


def _validate(tmp_path, robot, **plan_kwargs):
    demo, out = handmade.standing_demo(tmp_path, robot, **plan_kwargs)
    outcome = run_stage("validate", demo, out_root=out)
    validation = json.loads((outcome.stage_dir / "validation.json").read_text())
    return outcome, validation


def _value(validation, name):
    return validation["criteria"][name]["value"]


def _pitched_home(robot, degrees: float):
    """The home posture tipped forward about y, standing on its toes (the sole frames on z = 0)."""
    q = robot.home_q(x=-0.3)
    q[3:7] = Rotation.from_euler("y", degrees, degrees=True).as_quat()  # Pinocchio stores x, y, z, w
    data = robot.forward(q)
    q[2] -= min(robot.frame_position(data, f) [2] for f in ("l_sole", "r_sole"))
    return q


def test_standing_plan_passes_every_criterion(tmp_path, robot):
    outcome, validation = _validate(tmp_path, robot)
    assert outcome.manifest["summary"]["verdict"] == "pass"
    assert validation["verdict"] == "pass" and validation["failed"] == []
    assert set(validation["criteria"]) == set(CRITERIA)
    assert _value(validation, "no_fall_base_position") < 0.01          # m: sags a few mm at most
    assert _value(validation, "no_fall_base_angle") < 2.0              # deg
    assert _value(validation, "no_fall_trunk_contact") == 0.0
    # both soles carry COMAN's weight, about half each, and stay on their planned points
    stage = validation["contact_stages"][0]
    forces = {c["link"]: c["force_n"] for c in stage["contacts"]}
    assert set(forces) == {"LFoot", "RFoot"}
    assert sum(forces.values()) == pytest.approx(COMAN_WEIGHT_N, rel=0.03)
    assert forces["LFoot"] == pytest.approx(forces["RFoot"], rel=0.1)
    assert _value(validation, "contact_fidelity_force") == pytest.approx(min(forces.values()))
    assert _value(validation, "contact_fidelity_position") < 0.005
    assert stage["unplanned"] == {} and _value(validation, "unplanned_contact") == 0.0
    assert _value(validation, "final_floor_contact") == 0.0            # feet are planned on the floor
    assert _value(validation, "final_base_drift") < 0.002
    assert 1e-5 < _value(validation, "max_penetration") < 0.003        # soft contacts sink a little
    assert _value(validation, "support_slip") < 0.001
    # where it slid, per plan phase: the plan's hold and the final hold are measured apart
    slides = validation["criteria"]["support_slip"]["detail"]["largest_slides"]
    assert 0 < len(slides) <= load_config(None, ())["validate"]["slip_report_count"]
    assert {s["link"] for s in slides} <= {"LFoot", "RFoot"} and {s["contact_stage"] for s in slides} == {0}
    assert {s["phase"] for s in slides} <= {"hold", "final_hold"}
    assert [s["slide_m"] for s in slides] == sorted((s["slide_m"] for s in slides), reverse=True)
    assert max(s["slide_m"] for s in slides) <= _value(validation, "support_slip") + 1e-5  # a part of its phase
    # standing soles never reach the friction limit: what little they slide is the soft contacts' creep
    detail = validation["criteria"]["support_slip"]["detail"]
    for foot in ("LFoot", "RFoot"):
        assert detail["at_friction_limit_m"][foot] == 0.0 and detail["friction_limit_s"][foot] == 0.0
        assert detail["below_friction_limit_m"][foot] == pytest.approx(detail["per_link_m"][foot], abs=1e-5)
    assert _value(validation, "tracking_error") < 0.01
    assert _value(validation, "servo_saturation") == 0.0
    assert validation["duration_s"] == pytest.approx(5.0)              # 3 s plan + 2 s final hold
    assert validation["settle"]["time_s"] == pytest.approx(1.0)
    for name, result in validation["criteria"].items():
        assert result["passed"] and result["threshold"] == load_config(None, ())["validate"][
            {"no_fall_base_position": "base_position_tolerance_m", "no_fall_base_angle": "base_angle_tolerance_deg",
             "no_fall_trunk_contact": "trunk_contact_force_n", "contact_fidelity_force": "contact_force_min_n",
             "contact_fidelity_position": "contact_position_tolerance_m", "unplanned_contact": "unplanned_force_max_n",
             "final_floor_contact": "final_floor_force_max_n", "final_base_drift": "final_base_drift_m",
             "max_penetration": "max_penetration_m", "support_slip": "support_slip_m",
             "tracking_error": "tracking_error_mean_m", "servo_saturation": "saturation_fraction_max"}[name]]

    # sim.parquet: 100 Hz over 5 s, base, joints, forces, tracking errors, provenance metadata
    sim = pd.read_parquet(outcome.stage_dir / "sim.parquet")
    assert len(sim) == 501 and sim["time_s"].iloc[-1] == pytest.approx(5.0)
    for column in ("time_s", "segment", "contact_stage", *BASE_COLUMNS, *robot.joint_names, *FORCE_COLUMNS,
                   *TRACK_COLUMNS, *SLIDE_COLUMNS, *FRICTION_COLUMNS, *SIM_METRICS):
        assert column in sim.columns
    assert sim["slide_LFoot_mps"].max() < 0.01 and sim["slide_LHand_mps"].max() == 0.0  # standing still
    # standing still needs next to no friction, and none where nothing touches
    assert (sim["friction_LFoot_n"] <= 0.5 * sim["force_LFoot_n"] + 1e-9).all()
    assert sim["friction_LFoot_n"].iloc[150:].max() < 0.05 * sim["force_LFoot_n"].iloc[150]
    assert sim["friction_LHand_n"].max() == 0.0
    assert (sim["segment"] == "final_hold").sum() == 200
    assert sim["force_LFoot_n"].iloc[150] == pytest.approx(forces["LFoot"], rel=0.05)
    assert sim["force_LHand_n"].max() == 0.0
    assert sim["base_z"].iloc[-1] == pytest.approx(robot.home_q()[2], abs=0.005)
    assert parquet_metadata(outcome.stage_dir / "sim.parquet")["stage"] == "validate"

    # sim.mcap: robot transforms, joints and contacts at 25 Hz, the scene once
    summary = summarize_mcap(outcome.stage_dir / "sim.mcap")
    topics = summary["topics"]
    assert topics[TOPIC_SCENE] == {"schema": "foxglove.SceneUpdate", "messages": 1}
    for topic, schema in ((TOPIC_TRANSFORMS, "foxglove.FrameTransforms"), (TOPIC_JOINTS, "foxglove.JointStates"),
                          (TOPIC_CONTACTS, "foxglove.SceneUpdate")):
        assert topics[topic] == {"schema": schema, "messages": 126}
    assert summary["end_s"] == pytest.approx(5.0)
    _, t, message = next(m for m in read_messages(outcome.stage_dir / "sim.mcap", TOPIC_CONTACTS) if m[1] > 2.0)
    arrows = message["entities"][0]["arrows"]
    assert len(arrows) == 2                      # one centre of pressure per sole, pushing up
    assert sum(a["shaft_length"] for a in arrows) / 0.002 == pytest.approx(COMAN_WEIGHT_N, rel=0.05)
    for arrow, sphere in zip(arrows, message["entities"][0]["spheres"]):
        assert arrow["pose"]["orientation"]["y"] == pytest.approx(-np.sqrt(0.5), abs=1e-4)  # +x turned to +z
        assert abs(sphere["pose"]["position"]["y"]) == pytest.approx(0.0726, abs=0.005)      # under each sole
        assert sphere["pose"]["position"]["z"] == pytest.approx(0.0, abs=0.001)
    _, _, joints = next(read_messages(outcome.stage_dir / "sim.mcap", TOPIC_JOINTS))
    assert [j["name"] for j in joints["joints"]] == robot.joint_names

    # deterministic: a forced re-run gives the same bytes; no wall-clock time in the artifacts
    again = run_stage("validate", tmp_path / "demo", out_root=tmp_path / "out", force=True)
    assert again.manifest["outputs"] == outcome.manifest["outputs"]
    assert "wall" not in (outcome.stage_dir / "validation.json").read_text()


def test_hand_contact_never_made_fails_contact_fidelity(tmp_path, robot):
    outcome, validation = _validate(tmp_path, robot, extra={"LHand": ("obstacle_top", (0.05, 0.15, 0.25))})
    assert validation["verdict"] == "fail"
    assert "contact_fidelity_force" in validation["failed"]
    assert "contact_fidelity_position" in validation["failed"]
    assert not any(name.startswith("no_fall") for name in validation["failed"])
    hand = next(c for c in validation["contact_stages"][0]["contacts"] if c["link"] == "LHand")
    assert hand["force_n"] == 0.0 and hand["touching_surface"] is None and not hand["passed"]
    assert hand["distance_m"] > 0.3              # the hand hangs at the side, 0.35 m from the table top
    assert validation["criteria"]["contact_fidelity_force"]["detail"] == {
        "contact_stage": 0, "link": "LHand", "surface": "obstacle_top"}
    summary = outcome.manifest["summary"]
    assert summary["verdict"] == "fail"
    assert summary["failed_values"]["contact_fidelity_force"] == {"value": 0.0, "comparison": ">=", "threshold": 1.0,
                                                                  "unit": "N"}


def test_contact_left_out_of_plan_is_unplanned(tmp_path, robot):
    """Negative control: a plan whose stage lost its RFoot contact, played on a robot standing on both feet."""
    demo, out = handmade.standing_demo(tmp_path, robot)
    upstream = out / "robot_h0.250" / "transitions"
    contacts = pq.read_table(upstream / "stage_contacts.parquet").to_pandas()
    pq.write_table(pa.Table.from_pandas(contacts[contacts["link"] != "RFoot"], preserve_index=False),
                   upstream / "stage_contacts.parquet")
    write_json_atomic(upstream / "manifest.json", {"stage": "transitions", "status": "ok", "outputs": {
        p.name: sha256_file(p) for p in (upstream / "trajectory.parquet", upstream / "stage_contacts.parquet")}})
    validation = json.loads((run_stage("validate", demo, out_root=out).stage_dir / "validation.json").read_text())
    assert validation["failed"] == ["unplanned_contact", "final_floor_contact"]
    assert validation["criteria"]["unplanned_contact"]["detail"] == {"contact_stage": 0, "shape": "RFoot"}
    assert _value(validation, "unplanned_contact") == pytest.approx(COMAN_WEIGHT_N / 2, rel=0.1)


def test_falling_posture_fails_no_fall_and_cli_exits_1(tmp_path, robot, capsys):
    demo, out = handmade.standing_demo(tmp_path, robot, q=_pitched_home(robot, 25.0))
    assert cli.main(["stage", "validate", str(demo), "--out", str(out)]) == 1
    validation = json.loads((out / "robot_h0.250" / "validate" / "validation.json").read_text())
    assert validation["verdict"] == "fail"
    for name in ("no_fall_base_position", "no_fall_base_angle", "no_fall_trunk_contact"):
        assert name in validation["failed"]
    assert _value(validation, "no_fall_base_angle") > 30.0     # it ends on its chest
    assert _value(validation, "no_fall_trunk_contact") > 50.0
    assert "verdict: \"fail\"" in capsys.readouterr().out


def test_bad_trajectory_is_an_input_error_naming_file_and_frame(tmp_path, robot):
    traj_path, contacts_path = handmade.standing_plan(tmp_path, robot, duration_s=0.5)
    table = pq.read_table(traj_path)
    times = table.column("time_s").to_numpy().copy()
    times[7] = times[6]
    pq.write_table(table.set_column(0, "time_s", pa.array(times)), traj_path)
    with pytest.raises(InputError, match=r"trajectory.parquet.*frame 7.*increase"):
        load_plan(traj_path, contacts_path, robot.joint_names)
    pq.write_table(table.drop(["LKneeSag"]), traj_path)
    with pytest.raises(InputError, match=r"missing columns \['LKneeSag'\]"):
        load_plan(traj_path, contacts_path, robot.joint_names)


def test_plan_interpolates_joints_and_base(tmp_path, robot):
    q0, q1 = robot.home_q(x=-0.3), robot.home_q(x=-0.2)
    q1[robot.q_index["LKneeSag"]] = 0.9
    first = handmade.trajectory_table(robot, q0, 0.0, ["LFoot", "RFoot"])
    second = handmade.trajectory_table(robot, q1, 0.0, ["LFoot"], stage=1)
    table = pa.concat_tables([first, second.set_column(0, "time_s", pa.array([0.1]))])
    paths = handmade.write_plan(tmp_path, table, handmade.stage_contacts_table(robot, q0, {"LFoot": "floor"}))
    plan = load_plan(*paths, robot.joint_names)
    knee = robot.joint_names.index("LKneeSag")
    assert plan.joints_at(np.array([0.025]))[0, knee] == pytest.approx(0.5 + 0.25 * 0.4)
    assert plan.base_at(np.array([0.05]))[0][0, 0] == pytest.approx(-0.25)
    for t in (-0.1, 0.0, 0.025, 0.1, 0.3):                       # one instant: the same interpolation, clamped
        pos, quat = plan.base_at(np.array([t]))
        expected = robot.q_from_joints(pos[0], quat[0], plan.joints_at(np.array([t]))[0])
        np.testing.assert_allclose(plan.q_at(robot, t), expected, atol=1e-12)
    assert plan.active_at(np.array([0.05, 0.1, 0.2])).tolist() == [
        [link in ("LFoot", "RFoot") for link in LINKS], [link == "LFoot" for link in LINKS],
        [link == "LFoot" for link in LINKS]]
    assert plan.mid_hold_time(1) == pytest.approx(0.1)


def test_contact_reader_agrees_with_mujoco_and_names_obstacle_faces(robot):
    import mujoco

    from models import build_mujoco_scene
    from stages.validate.simulate import ContactReader

    scene = build_mujoco_scene(obstacle_size=(0.8, 1.2, 0.25), friction=0.5, robot=robot)
    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    mujoco.mj_step(scene.model, scene.data, nstep=250)
    reader = ContactReader(scene, (0.8, 1.2, 0.25))
    force, deepest, centres, _, _ = reader.read(with_points=True)
    wrench, reference = np.zeros(6), 0.0
    for i in range(scene.data.ncon):
        mujoco.mj_contactForce(scene.model, scene.data, i, wrench)
        reference += wrench[0]
    assert scene.data.ncon == 8                                   # four corners of each foot box
    assert force.sum() == pytest.approx(reference, rel=1e-9)
    assert force.sum() == pytest.approx(COMAN_WEIGHT_N, rel=0.02)
    assert 0.0 < deepest < 0.001
    assert [round(c[2]) for c in centres] == [round(f) for f in force.sum(axis=1) if f > 0]
    # pushes on the robot: up, towards -x, +x, +y, -y; a shin on the front edge pushed nearly straight up
    faces = reader.obstacle_faces(np.array([[0, 0, 1], [-1, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0],
                                            [-0.099, 0, 0.995]], dtype=float))
    assert [SURFACES[f] for f in faces] == ["obstacle_top", "obstacle_front", "obstacle_back", "obstacle_left",
                                            "obstacle_right", "obstacle_top"]


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_friction_forces_balance_a_horizontal_push(robot, cone):
    """COMAN standing, its pelvis pushed by 20 N along +x and 10 N along -y: the friction the reader finds is
    the tangential part of MuJoCo's contact forces as mj_contactForce recovers them (from the elliptic cones'
    rows or the pyramid's edges), all on the two soles, each within mu of its normal force; on the scene's
    elliptic cones, where the robot comes to rest, it balances the push (soft pyramidal friction creeps)."""
    import mujoco

    from models import build_mujoco_scene
    from stages.validate.simulate import ContactReader

    scene = build_mujoco_scene(obstacle_size=(0.8, 1.2, 0.25), friction=0.5, robot=robot)
    model, data = scene.model, scene.data
    if cone == "pyramidal":
        model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    push = np.array([20.0, -10.0, 0.0])
    data.xfrc_applied[model.body("Waist").id, :3] = push
    mujoco.mj_step(model, data, nstep=1000)
    reader = ContactReader(scene, (0.8, 1.2, 0.25))
    sample = reader.read()
    soles = [reader.shape_names.index(name) for name in ("LFoot", "RFoot")]
    if cone == "elliptic":
        np.testing.assert_allclose(sample.friction[soles].sum(axis=0), -push, atol=0.3)
    others = np.delete(np.arange(len(reader.shape_names)), soles)
    assert not sample.friction[others].any()
    assert np.all(np.linalg.norm(sample.friction[soles], axis=1) <= 0.5 * sample.force[soles].sum(axis=1))
    wrench, tangential = np.zeros(6), np.zeros(3)
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, wrench)
        frame = data.contact[i].frame.reshape(3, 3)
        sign = 1.0 if reader.shape_of_geom[data.contact[i].geom[1]] >= 0 else -1.0  # on the robot's geom
        tangential += sign * (wrench[1] * frame[1] + wrench[2] * frame[2])
    np.testing.assert_allclose(sample.friction.sum(axis=0), tangential, atol=1e-9)


def test_snapshots_reduced_together_equal_reading_sample_by_sample(robot):
    """The log keeps a snapshot of the contacts at every sample and reduces them after the run: COMAN
    dropped 1 cm onto its soles (a sample in the air, then landing and settling) gives the forces,
    penetrations, sliding velocities and centres of pressure of reading each sample on its own."""
    import mujoco

    from models import build_mujoco_scene
    from stages.validate.simulate import ContactReader

    scene = build_mujoco_scene(obstacle_size=(0.8, 1.2, 0.25), friction=0.5, robot=robot)
    q = robot.home_q(x=-0.3)
    q[2] += 0.01
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    reader = ContactReader(scene, (0.8, 1.2, 0.25))
    snapshots, reads = [], []
    for _ in range(6):
        snapshots.append(reader.snapshot())
        reads.append(reader.read(with_points=True))
        mujoco.mj_step(scene.model, scene.data, nstep=40)
    assert snapshots[0] is None and reads[0].force.sum() == 0.0  # in the air
    assert reads[-1].force.sum() > 100.0                        # landed
    rows = reader.rows(snapshots)
    force, deepest, slide, friction = reader.reduce(rows, len(snapshots))
    centres = reader.pressure_centres(rows, list(range(len(snapshots))))
    for k, sample in enumerate(reads):
        np.testing.assert_allclose(force[k], sample.force, rtol=1e-12, atol=1e-12)
        assert deepest[k] == pytest.approx(sample.deepest, abs=1e-15)
        np.testing.assert_allclose(slide[k], sample.slide, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(friction[k], sample.friction, rtol=1e-12, atol=1e-12)
        assert len(centres[k]) == len(sample.centres)
        for (point, push, total), (point_1, push_1, total_1) in zip(centres[k], sample.centres):
            np.testing.assert_allclose(point, point_1, atol=1e-12)
            np.testing.assert_allclose(push, push_1, atol=1e-12)
            assert total == pytest.approx(total_1, rel=1e-12)


def test_sliding_velocity_is_the_tangential_velocity_of_the_material_points_at_the_contacts(robot):
    """COMAN standing on both soles, given a base velocity: a glide along x slides both soles at that speed;
    a vertical speed and a rotation about the line through the soles' front corners (tipping forward over
    the toes, which rolls a body point high above the floor sideways) slide nothing."""
    import mujoco

    from models import build_mujoco_scene
    from models.mujoco_scene import FREE_JOINT
    from stages.validate.simulate import ContactReader

    scene = build_mujoco_scene(obstacle_size=(0.8, 1.2, 0.25), friction=0.5, robot=robot)
    q = robot.home_q(x=-0.3)
    scene.set_qpos_from_pin(q)
    scene.hold(q)
    model, data = scene.model, scene.data
    mujoco.mj_step(model, data, nstep=250)
    reader = ContactReader(scene, (0.8, 1.2, 0.25))
    soles = [reader.shape_names.index(name) for name in ("LFoot", "RFoot")]
    root = model.joint(FREE_JOINT)
    free, body = root.dofadr[0], root.bodyid[0]
    qpos0 = data.qpos.copy()
    corners = data.contact.pos[:data.ncon]
    pivot = corners[corners[:, 0] > corners[:, 0].mean()].mean(axis=0)  # on the front corners' line

    def slide_for(linear, angular):
        data.qpos[:] = qpos0
        data.qvel[:] = 0.0
        # MuJoCo's free joint: linear velocity of the body origin in the world, angular in the body frame
        rotation, origin = data.xmat[body].reshape(3, 3), data.xpos[body]
        data.qvel[free:free + 3] = np.asarray(linear) + np.cross(angular, origin - pivot)
        data.qvel[free + 3:free + 6] = rotation.T @ np.asarray(angular)
        mujoco.mj_forward(model, data)
        return reader.read().slide[soles]

    np.testing.assert_allclose(slide_for((0.1, 0.0, 0.0), (0.0, 0.0, 0.0)), [[0.1, 0, 0], [0.1, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(slide_for((0.0, 0.0, 0.2), (0.0, 0.0, 0.0)), 0.0, atol=1e-9)
    # the corners sit within a millimetre of the pivot's height: 0.5 rad/s slides them < 1 mm/s
    np.testing.assert_allclose(slide_for((0.0, 0.0, 0.0), (0.0, 0.5, 0.0)), 0.0, atol=1e-3)
    pelvis = data.xpos[body] - pivot
    assert np.linalg.norm(np.cross((0.0, 0.5, 0.0), pelvis)[:2]) > 0.2  # while the pelvis rolls at > 0.2 m/s


def test_squat_trajectory_is_tracked_and_passes(tmp_path, robot):
    plan = load_plan(*handmade.squat_plan(tmp_path / "plan", robot, duration_s=2.0, knee_max=1.1),
                     robot.joint_names)
    config = load_config(None, ())
    from stages.validate import validate_plan
    validation, log, series, _ = validate_plan(plan, config["validate"], config["model"], (0.8, 1.2, 0.25))
    assert validation["verdict"] == "pass", validation["failed"]
    # the pelvis goes down by about 5 cm and back; the simulated one follows within a few millimetres
    knee = robot.joint_names.index("LKneeSag")
    assert log.joints[:, knee].max() == pytest.approx(1.1, abs=0.05)
    planned_drop = plan.base[:, 2].max() - plan.base[:, 2].min()
    assert planned_drop > 0.04
    assert log.base_pos[:, 2].max() - log.base_pos[:, 2].min() == pytest.approx(planned_drop, abs=0.005)
    assert _value(validation, "no_fall_base_position") < 0.02        # the servos lag the motion a little
    assert _value(validation, "tracking_error") < 0.01
    assert _value(validation, "support_slip") < 0.002
    assert series["torque_ratio"].max() < 0.8          # knees work harder, far from the 50 Nm limit


def test_log_rate_must_divide_the_physics_rate(tmp_path, robot):
    from mcplan.errors import ConfigError
    from stages.validate import validate_plan

    plan = load_plan(*handmade.standing_plan(tmp_path, robot, duration_s=0.2), robot.joint_names)
    config = load_config(None, ())
    with pytest.raises(ConfigError, match=r"validate.log_rate_hz=300.* 500 Hz"):
        validate_plan(plan, {**config["validate"], "log_rate_hz": 300.0}, config["model"], (0.8, 1.2, 0.25))
    with pytest.raises(ConfigError, match=r"trunk_shapes.*\['Head'\]"):
        validate_plan(plan, {**config["validate"], "trunk_shapes": ["Waist", "Head"]}, config["model"],
                      (0.8, 1.2, 0.25))


# ---------------------------------------------------------------- a hand placed on the obstacle

TABLE_HEIGHT = 0.5   # m: a table COMAN reaches from standing by leaning forward
ARM = ("WaistSag", "LShSag", "LShLat", "LShYaw", "LElbj")


def _reach(robot, q, target, joints=ARM, iterations=300):
    """Damped least squares on a few joints: the l_hand frame at ``target`` with its z axis (the inward
    surface normal) pointing up, as a hand lying on a table top needs."""
    import pinocchio as pin

    q = q.copy()
    data, frame = robot.create_data(), robot.frame_id("l_hand")
    v_cols = [robot.v_index[j] for j in joints]
    q_rows = [robot.q_index[j] for j in joints]
    k = [robot.joint_names.index(j) for j in joints]
    for _ in range(iterations):
        pin.framesForwardKinematics(robot.model, data, q)
        placement = data.oMf[frame]
        jac = pin.computeFrameJacobian(robot.model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        a = np.vstack([jac[:3, v_cols], jac[3:5, v_cols]])
        error = np.concatenate([target - placement.translation, np.cross(placement.rotation[:, 2], (0, 0, 1))[:2]])
        step = a.T @ np.linalg.solve(a @ a.T + 1e-3 * np.eye(len(error)), np.clip(error, -0.05, 0.05))
        q[q_rows] = np.clip(q[q_rows] + step, robot.lower[k], robot.upper[k])
    return q


def _hand_on_table_plan(robot, folder, plan_the_hand: bool = True):
    """C0 {LFoot, RFoot} held 1 s -> C1 {LFoot, RFoot, LHand}: the left forearm tip is lifted (elbow
    flexed, so it clears the table edge), brought above the table, placed on its top and held 1.5 s."""
    home = robot.home_q(x=-0.17)
    point = np.array([0.04, 0.15, TABLE_HEIGHT])
    contact = _reach(robot, home, point)
    above = _reach(robot, contact, point + (0, 0, 0.03), joints=ARM[1:])
    tucked, raised = home.copy(), home.copy()
    tucked[robot.q_index["LElbj"]] = -2.2
    for name, value in (("LShSag", -0.5), ("LElbj", -1.5), ("WaistSag", contact[robot.q_index["WaistSag"]])):
        raised[robot.q_index[name]] = value
    feet = {"LFoot": "floor", "RFoot": "floor"}
    trajectory = handmade.concat_segments(
        handmade.trajectory_table(robot, home, 1.0, list(feet), 0),
        handmade.segment_table(robot, home, tucked, 1.0, list(feet), 1, "lift"),
        handmade.segment_table(robot, tucked, raised, 1.0, list(feet), 1, "move"),
        handmade.segment_table(robot, raised, above, 1.5, list(feet), 1, "move"),
        handmade.segment_table(robot, above, contact, 1.0, list(feet), 1, "place"),
        handmade.segment_table(robot, contact, contact, 1.5, [*feet, "LHand"], 1, "hold"))
    stage1 = {**feet, "LHand": "obstacle_top"} if plan_the_hand else feet
    contacts = pa.concat_tables([handmade.stage_contacts_table(robot, home, feet, stage=0),
                                 handmade.stage_contacts_table(robot, home, stage1, {"LHand": point}, stage=1)])
    return load_plan(*handmade.write_plan(folder, trajectory, contacts), robot.joint_names)


def _validate_directly(plan):
    from stages.validate import validate_plan

    config = load_config(None, ())
    return validate_plan(plan, config["validate"], config["model"], (0.8, 1.2, TABLE_HEIGHT))


def test_hand_placed_on_the_table_top_passes(tmp_path, robot):
    validation, log, series, _ = _validate_directly(_hand_on_table_plan(robot, tmp_path))
    assert validation["verdict"] == "pass", validation["failed"]
    stage0, stage1 = validation["contact_stages"]
    assert (stage0["time_s"], stage1["time_s"]) == (0.5, pytest.approx(6.25, abs=0.01))  # mid-holds
    hand = next(c for c in stage1["contacts"] if c["link"] == "LHand")
    assert hand["touching_surface"] == "obstacle_top"
    assert 3.0 < hand["force_n"] < 30.0            # the forearm rests on the table with a few newtons
    assert hand["distance_m"] < 0.015
    assert stage1["unplanned"] == {}
    # the feet carry the rest of COMAN's weight
    feet = sum(c["force_n"] for c in stage1["contacts"] if c["link"] != "LHand")
    assert feet + hand["force_n"] == pytest.approx(COMAN_WEIGHT_N, rel=0.03)
    assert _value(validation, "no_fall_base_angle") < 5.0
    assert series["contact_stage"][0] == 0 and series["contact_stage"][-1] == 1


def test_hand_contact_removed_from_the_plan_is_an_unplanned_contact(tmp_path, robot):
    """Negative control: the same motion, but stage C1's LHand contact left out of stage_contacts."""
    validation, *_ = _validate_directly(_hand_on_table_plan(robot, tmp_path, plan_the_hand=False))
    assert validation["failed"] == ["unplanned_contact"]
    assert validation["criteria"]["unplanned_contact"]["detail"] == {"contact_stage": 1, "shape": "LForearm"}
    assert 5.0 < _value(validation, "unplanned_contact") < 30.0


def test_contact_press_moves_the_hand_into_the_table_and_keeps_the_soles(tmp_path, robot, config):
    """The press offsets move the planned hand contact its depth into the table top and leave both soles
    where they are (forward kinematics of the offset targets)."""
    from stages.validate.press import ContactPress

    plan = _hand_on_table_plan(robot, tmp_path)
    press = ContactPress(robot, plan, [s.name for s in robot.shapes], config["validate"])
    hold = plan.mid_hold_time(1)
    press.normal["LHand"] = np.array([0.0, 0.0, 1.0])
    q = plan.q_at(robot, hold)
    offsets = press.offsets(q, {"LHand": 0.005}, ["LFoot", "RFoot"])
    pressed = q.copy()
    for j, name in enumerate(plan.joint_names):
        pressed[robot.q_index[name]] += offsets[j]
    before, after = robot.forward(q), robot.forward(pressed)
    frame = {link: robot.contact_links[link].frame_id for link in ("LHand", "LFoot", "RFoot")}
    sink = before.oMf[frame["LHand"]].translation[2] - after.oMf[frame["LHand"]].translation[2]
    assert sink == pytest.approx(0.005, abs=2e-4)
    for sole in ("LFoot", "RFoot"):
        assert np.linalg.norm(after.oMf[frame[sole]].translation - before.oMf[frame[sole]].translation) < 2e-4


def test_contact_press_regulates_the_depth_on_the_measured_force(tmp_path, robot, config):
    """An unloaded planned hand is pressed deeper at press_gain x force deficit per second, from a ramp into
    press_min_m; a loaded one backs off to press_min_m; a released one lets go at press_release_mps; the
    soles are never pressed."""
    from stages.validate.press import ContactPress

    params = config["validate"]
    names = [s.name for s in robot.shapes]
    plan = _hand_on_table_plan(robot, tmp_path)
    press = ContactPress(robot, plan, names, params)
    hold, dt = plan.mid_hold_time(1), 0.1
    force = np.zeros((len(names), len(SURFACES)))
    assert not press.update(0.5, force, dt).any()          # C0: the soles alone, nothing to press
    ramp = float(params["press_release_mps"]) * dt
    press.update(hold, force, dt)
    integral = params["press_gain_m_per_ns"] * params["press_force_n"] * dt
    assert press.depth["LHand"] == pytest.approx(max(ramp, integral))
    for _ in range(200):                                    # never touching: pressed to the deepest
        press.update(hold, force, dt)
    assert press.depth["LHand"] == pytest.approx(params["press_max_m"])
    force[names.index("LForearm"), SURFACES.index("obstacle_top")] = 100.0
    for _ in range(200):                                    # carrying 100 N: back to the minimum press
        press.update(hold, force, dt)
    assert press.depth["LHand"] == pytest.approx(params["press_min_m"])
    assert press.depth["LFoot"] == press.depth["RFoot"] == 0.0
    press.plan.active[:] = False                            # the hand leaves the contact set
    press.update(hold, force, dt)
    assert press.depth["LHand"] == pytest.approx(params["press_min_m"] - ramp)


def test_contact_press_loads_the_planned_hand_in_physics(tmp_path, robot, config):
    """In physics the pressed hand carries at least 5 N more than under plain position control."""
    from stages.validate import validate_plan

    plan = _hand_on_table_plan(robot, tmp_path)
    forces = {}
    for target in (0.0, 10.0):
        params = {**config["validate"], "press_force_n": target}
        validation, *_ = validate_plan(plan, params, config["model"], (0.8, 1.2, TABLE_HEIGHT))
        forces[target] = next(c["force_n"] for c in validation["contact_stages"][1]["contacts"] if c["link"] == "LHand")
    assert forces[10.0] > forces[0.0] + 5.0, forces
