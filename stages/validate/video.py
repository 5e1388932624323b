"""sim.mp4: the simulated run rendered offscreen by MuJoCo (``mcplan stage validate DEMO --video``).

The video replays the samples kept for sim.mcap (log.frames, every 1 / mcap_rate_hz): the robot's
body poses and joints are set on the scene's model, its kinematics updated and the scene rendered
from a camera that follows the pelvis, with the contact forces as arrows (validate.video_force_arrow_m_per_n)
and the plan's time, stage and phase written in a corner. Every ``video_speed * mcap_rate_hz /
video_fps``-th sample becomes a frame, so the video plays video_speed times faster than real time.

Rendering needs an offscreen OpenGL context without a screen: EGL (Mesa's software renderer does, no GPU
needed) or OSMesa. MUJOCO_GL=egl or MUJOCO_GL=osmesa picks one; unset, EGL is tried first. The frames
are encoded as H.264 by the ffmpeg that the imageio-ffmpeg package carries.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mcplan import render
from stages.validate.plan_input import Plan
from stages.validate.simulate import SimLog

ARROW_RGBA = np.array(render.ARROW_RGBA, np.float32)


def gl_context(width: int, height: int):
    """A current offscreen OpenGL context for sim.mp4 (mcplan.render's, errors naming validate)."""
    return render.gl_context(width, height, "--video", stage="validate")


def check_offscreen() -> None:
    """Fail before the simulation, not after it, when no offscreen context can be had."""
    gl_context(8, 8).free()


def frame_samples(log: SimLog, params: dict) -> list[int]:
    """Indices into log.frames that become video frames."""
    step = max(1, int(round(float(params["video_speed"]) * float(params["mcap_rate_hz"])
                            / float(params["video_fps"]))))
    return list(range(0, len(log.frames), step))


def caption(plan: Plan, t: float) -> str:
    """The corner text of the frame at log time t: time, and the plan's stage and phase (or the final hold)."""
    if t > plan.duration_s:
        return f"t = {t:6.2f} s   final hold"
    instant = np.array([plan.time_s[0] + t])
    return f"t = {t:6.2f} s   C{int(plan.contact_stage_at(instant)[0])} {plan.phase_at(instant)[0]}"


class Camera:
    """A camera following the pelvis: it looks at the base's position, smoothed over about a second of video."""

    def __init__(self, params: dict, start: np.ndarray):
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = float(params["video_camera_distance_m"])
        self.camera.azimuth = float(params["video_camera_azimuth_deg"])
        self.camera.elevation = float(params["video_camera_elevation_deg"])
        self.target = np.asarray(start, float).copy()
        self.blend = min(1.0, 1.0 / max(float(params["video_fps"]), 1.0))

    def follow(self, base: np.ndarray) -> mujoco.MjvCamera:
        self.target += self.blend * (np.asarray(base, float) - self.target)
        self.camera.lookat[:] = self.target
        return self.camera


def add_force_arrows(scene: mujoco.MjvScene, points, metres_per_newton: float) -> None:
    """One arrow per centre of pressure, along the push of the surface on the robot, force x scale long."""
    for point, push, force in points:
        if force <= 0 or scene.ngeom >= scene.maxgeom:
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9), ARROW_RGBA)
        start = np.asarray(point, float)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.01, start,
                             start + force * metres_per_newton * np.asarray(push, float))
        scene.geomorder[scene.ngeom] = scene.ngeom  # mjr_render draws in the order mjv_updateScene sorted
        scene.ngeom += 1


def prepare_model(scene, width: int, height: int):
    """The scene's model set up for the video: framebuffer size, a brighter head light (the scene has no lights
    of its own) and the robot tinted and a little transparent."""
    model = scene.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.6
    model.geom_rgba[list(scene.geom_index.values())] = render.ROBOT_RGBA
    return model


def h264_writer(path: Path, width: int, height: int, fps: float):
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, codec="libx264",
                                         pix_fmt_out="yuv420p", macro_block_size=8,
                                         output_params=["-preset", "veryfast"])
    writer.send(None)  # starts ffmpeg
    return writer


def render_video(path: Path, scene, log: SimLog, plan: Plan, params: dict) -> int:
    """Write sim.mp4 to ``path``; returns the number of frames."""
    width, height = (int(v) for v in params["video_size"])
    model = prepare_model(scene, width, height)
    context = gl_context(width, height)
    writer = None
    try:
        data = mujoco.MjData(model)
        free = int(model.joint(model.body_jntadr[1]).qposadr[0])
        joint_qpos = [int(model.joint(name).qposadr[0]) for name in plan.joint_names]
        view = mujoco.MjvScene(model, maxgeom=2000)
        render = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, render)
        viewport = mujoco.MjrRect(0, 0, width, height)
        options, perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
        pixels = np.empty((height, width, 3), np.uint8)
        camera = Camera(params, log.frames[0][1][0])
        arrow = float(params["video_force_arrow_m_per_n"])
        samples = frame_samples(log, params)
        writer = h264_writer(path, width, height, float(params["video_fps"]))
        for index in samples:
            t, xpos, xquat, points, joints = log.frames[index][:5]
            data.qpos[free:free + 3], data.qpos[free + 3:free + 7] = xpos[0], xquat[0]  # the root body's pose
            data.qpos[joint_qpos] = joints
            mujoco.mj_kinematics(model, data)
            mujoco.mjv_updateScene(model, data, options, perturb, camera.follow(xpos[0]),
                                   mujoco.mjtCatBit.mjCAT_ALL, view)
            add_force_arrows(view, points or [], arrow)
            mujoco.mjr_render(viewport, view, render)
            mujoco.mjr_overlay(mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, viewport,
                               caption(plan, t), "", render)
            mujoco.mjr_readPixels(pixels, None, viewport, render)
            writer.send(np.ascontiguousarray(pixels[::-1]))  # OpenGL rows run bottom-up
        return len(samples)
    finally:
        if writer is not None:
            writer.close()
        context.free()
