"""sim.mp4: the validate stage's optional video, rendered offscreen (EGL or OSMesa) and encoded as H.264."""

from __future__ import annotations

import json

import imageio_ffmpeg
import numpy as np
import pytest

from helpers import handmade
from helpers.offscreen import needs_gl
from mcplan.config import load_config
from mcplan.errors import StageError
from stages.validate import validate_plan
from stages.validate.plan_input import load_plan


def _read(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = reader.__next__()
    width, height = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]
    return meta, frames


@pytest.mark.slow  # renders a video
@needs_gl
def test_squat_video_has_one_frame_per_sample_and_shows_the_robot_moving(tmp_path, robot):
    from stages.validate.video import frame_samples, render_video

    plan = load_plan(*handmade.squat_plan(tmp_path / "plan", robot, duration_s=2.0, knee_max=1.1),
                     robot.joint_names)
    config = load_config(None, ())
    params = dict(config["validate"], video_speed=2.0)  # 25 Hz samples at 25 fps, every second one
    _, log, _, scene = validate_plan(plan, params, config["model"], (0.8, 1.2, 0.25))
    path = tmp_path / "sim.mp4"
    count = render_video(path, scene, log, plan, params)

    # 2 s of squat and 2 s of final hold at 25 Hz, every second sample: 50 frames (the first at t = 0)
    assert count == len(frame_samples(log, params)) == len(log.frames[::2])
    assert 49 <= count <= 51
    meta, frames = _read(path)
    assert tuple(meta["size"]) == (640, 480)
    assert meta["fps"] == pytest.approx(25.0)
    assert len(frames) == count
    # the robot is in the middle of the picture: there it differs from the corners' background
    first = frames[0].astype(float)
    centre, corner = first[200:280, 280:360].mean(axis=(0, 1)), first[440:, :40].mean(axis=(0, 1))
    assert np.abs(centre - corner).max() > 10
    # at the bottom of the squat (t = 1 s, frame 12) the picture has changed; during the final hold it has not
    assert np.abs(frames[12].astype(float) - first).mean() > 1.0
    assert np.abs(frames[-1].astype(float) - frames[-3].astype(float)).mean() < 0.5
    # deterministic: the same log renders to the same bytes
    again = tmp_path / "again.mp4"
    render_video(again, scene, log, plan, params)
    assert again.read_bytes() == path.read_bytes()


def test_an_unusable_opengl_choice_is_one_clear_error(monkeypatch):
    from stages.validate.video import gl_context

    monkeypatch.setenv("MUJOCO_GL", "glfw")
    with pytest.raises(StageError, match="MUJOCO_GL must be one of egl, osmesa"):
        gl_context(8, 8)


@pytest.mark.slow  # renders a video
@needs_gl
def test_video_flag_writes_sim_mp4_with_the_stage(tmp_path, robot):
    from mcplan import cli

    demo, out = handmade.standing_demo(tmp_path, robot, duration_s=0.5)
    assert cli.main(["stage", "validate", str(demo), "--out", str(out), "--video"]) == 0
    stage_dir = out / "robot_h0.250" / "validate"
    manifest = json.loads((stage_dir / "manifest.json").read_text())
    assert manifest["params"]["validate"]["video"] is True
    meta, frames = _read(stage_dir / "sim.mp4")
    assert len(frames) == manifest["summary"]["video_frames"] > 0
    assert "sim.mp4" in manifest["outputs"]


def test_video_without_offscreen_opengl_fails_before_simulating(tmp_path, robot, monkeypatch, capsys):
    from mcplan import cli

    demo, out = handmade.standing_demo(tmp_path, robot, duration_s=0.5)
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    assert cli.main(["stage", "validate", str(demo), "--out", str(out), "--video"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "MUJOCO_GL must be one of egl, osmesa" in err[0]
    assert not (out / "robot_h0.250" / "validate").exists()  # nothing half-written
