"""Offscreen pictures of COMAN and of the demonstrator: MuJoCo's renderer without a screen.

A ``Renderer`` draws one compiled MuJoCo model (COMAN's scene, or only the
floor and an obstacle for the demonstrator) from a ``View`` (a camera looking
at a point from an azimuth, an elevation and a distance, MuJoCo's
convention) and adds ``Marker``s of its own: spheres (contact points),
arrows (contact forces) and capsules (the demonstrator's bones).  Images are
RGB arrays, top row first; ``png`` and ``animation`` encode them.

Rendering needs an offscreen OpenGL context: EGL (Mesa's software renderer
does, no GPU needed) or OSMesa; MUJOCO_GL=egl or MUJOCO_GL=osmesa picks one,
unset EGL is tried first.  ``OffscreenUnavailable`` names what is missing.
"""

from __future__ import annotations

import importlib
import io
import os
from dataclasses import dataclass

import mujoco
import numpy as np

from mcplan.errors import StageError
from schemas import BASE_COLUMNS, LINKS

BACKENDS = ("egl", "osmesa")
ROBOT_RGBA = (0.55, 0.65, 0.9, 0.75)  # a little transparent: force arrows start inside the shapes
ARROW_RGBA = (0.9, 0.2, 0.1, 1.0)
BONE_RGBA = (0.95, 0.8, 0.55, 1.0)  # light against the floor and the obstacle
# one colour per contact link (schemas.LINKS order): left warm, right cool, hands / elbows / knees / feet apart
LINK_RGBA = dict(zip(LINKS, [(0.89, 0.10, 0.11, 1), (0.12, 0.47, 0.71, 1), (1.00, 0.50, 0.05, 1),
                             (0.17, 0.63, 0.17, 1), (0.58, 0.40, 0.74, 1), (0.09, 0.75, 0.81, 1),
                             (0.55, 0.34, 0.29, 1), (0.50, 0.50, 0.50, 1)]))


class OffscreenUnavailable(StageError):
    """No offscreen OpenGL context could be made."""


def gl_context(width: int, height: int, purpose: str = "rendering", stage: str | None = None):
    """A current offscreen OpenGL context (MUJOCO_GL's backend, else the first of BACKENDS that works);
    ``purpose`` and ``stage`` say in the error who needed it."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen and chosen not in BACKENDS:
        raise OffscreenUnavailable(f"{purpose} renders offscreen: MUJOCO_GL must be one of {', '.join(BACKENDS)} "
                                   f"(or unset), not {chosen!r}", stage=stage)
    failures = []
    for backend in [chosen] if chosen else BACKENDS:
        try:
            context = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
            context.make_current()
            return context
        except Exception as exc:  # a missing library surfaces as ImportError, OSError or a GL error
            failures.append(f"{backend}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
    raise OffscreenUnavailable(f"{purpose} needs offscreen OpenGL (EGL or OSMesa), none could be started ("
                               + "; ".join(failures) + "); `make system` installs Mesa's EGL", stage=stage)


@dataclass(frozen=True)
class View:
    """A camera: looks at ``lookat`` from ``distance_m`` away, at an azimuth about the vertical and an elevation
    (MuJoCo's free camera: azimuth 90 looks along +y, elevation < 0 looks down)."""
    name: str
    azimuth_deg: float
    elevation_deg: float
    distance_m: float

    def camera(self, lookat) -> mujoco.MjvCamera:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.azimuth, camera.elevation, camera.distance = self.azimuth_deg, self.elevation_deg, self.distance_m
        camera.lookat[:] = np.asarray(lookat, float)
        return camera

    def scaled(self, factor: float) -> "View":
        return View(self.name, self.azimuth_deg, self.elevation_deg, self.distance_m * factor)


def views(params: dict) -> list[View]:
    """The report's cameras from its config section (``views: {name: {azimuth_deg, elevation_deg, distance_m}}``)."""
    return [View(name, float(v["azimuth_deg"]), float(v["elevation_deg"]), float(v["distance_m"]))
            for name, v in params["views"].items()]


@dataclass(frozen=True)
class Marker:
    """A shape drawn on top of the model: "sphere" at ``a`` (``size`` = radius), "arrow" or "capsule" from
    ``a`` to ``b`` (``size`` = radius)."""
    kind: str
    a: tuple
    b: tuple | None = None
    size: float = 0.02
    rgba: tuple = ARROW_RGBA


_GEOMS = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "arrow": mujoco.mjtGeom.mjGEOM_ARROW,
          "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}


def _add_marker(scene: mujoco.MjvScene, marker: Marker) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    kind = _GEOMS[marker.kind]
    rgba = np.asarray(marker.rgba, np.float32)
    a = np.asarray(marker.a, float)
    if marker.kind == "sphere":
        mujoco.mjv_initGeom(geom, kind, np.full(3, marker.size), a, np.eye(3).ravel(), rgba)
    else:
        mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
        mujoco.mjv_connector(geom, kind, marker.size, a, np.asarray(marker.b, float))
    scene.geomorder[scene.ngeom] = scene.ngeom  # mjr_render draws in the order mjv_updateScene sorted
    scene.ngeom += 1


class Renderer:
    """Offscreen pictures of one model at ``width`` x ``height``; use as a context manager (it owns a GL context)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, purpose: str = "rendering"):
        self.model, self.width, self.height = model, int(width), int(height)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        model.vis.headlight.ambient[:] = 0.35
        model.vis.headlight.diffuse[:] = 0.6
        self.context = gl_context(self.width, self.height, purpose)
        self.data = mujoco.MjData(model)
        self.scene = mujoco.MjvScene(model, maxgeom=2000)
        # shadows and floor reflections cost most of a software-rendered frame and tell little here
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.render_context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.render_context)
        self.viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self.options, self.perturb = mujoco.MjvOption(), mujoco.MjvPerturb()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *_) -> None:
        self.close()

    def close(self) -> None:
        if self.context is not None:
            self.render_context.free()
            self.context.free()
            self.context = None

    def render(self, qpos, view: View, lookat, markers=(), caption: str = "") -> np.ndarray:
        """The model at ``qpos`` (None: the model's default) seen from ``view``, with ``markers`` (or a function of
        the posed MjData giving them, for markers placed on the robot); RGB, top row first."""
        if qpos is not None:
            self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mjv_updateScene(self.model, self.data, self.options, self.perturb, view.camera(lookat),
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        for marker in markers(self.data) if callable(markers) else markers:
            _add_marker(self.scene, marker)
        mujoco.mjr_render(self.viewport, self.scene, self.render_context)
        if caption:
            mujoco.mjr_overlay(mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                               self.viewport, caption, "", self.render_context)
        pixels = np.empty((self.height, self.width, 3), np.uint8)
        mujoco.mjr_readPixels(pixels, None, self.viewport, self.render_context)
        return np.ascontiguousarray(pixels[::-1])  # OpenGL rows run bottom-up


def robot_model(scene) -> mujoco.MjModel:
    """A MujocoScene's model tinted for pictures (the robot a little transparent, its sites hidden)."""
    model = scene.model
    model.geom_rgba[list(scene.geom_index.values())] = ROBOT_RGBA
    model.site_rgba[:, 3] = 0.0
    return model


def robot_qpos(scene, row) -> np.ndarray:
    """MuJoCo qpos of a table row with the base columns (schemas.BASE_COLUMNS) and one column per joint."""
    qpos = scene.model.qpos0.copy()
    free = int(scene.model.joint("root").qposadr[0])
    qpos[free:free + 7] = [float(row[c]) for c in BASE_COLUMNS]  # x, y, z, qw, qx, qy, qz: MuJoCo's order
    for name, address in scene.qpos_index.items():
        qpos[address] = float(row[name])
    return qpos


def world_model(obstacle_size, obstacle_origin=(0.0, 0.0, 0.0)) -> mujoco.MjModel:
    """Only the floor and an obstacle box (the demonstrator's world; the robot's scene has its own)."""
    from models.mujoco_scene import add_world

    spec = mujoco.MjSpec()
    add_world(spec, obstacle_size, obstacle_origin, friction=1.0)
    return spec.compile()


def png(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def animation(images: list[np.ndarray], fps: float) -> tuple[bytes, str]:
    """An animated WebP looping over ``images`` (GIF where Pillow has no WebP); (bytes, MIME type)."""
    from PIL import Image, features

    frames = [Image.fromarray(i) for i in images]
    buf = io.BytesIO()
    duration_ms = int(round(1000.0 / fps))
    if features.check("webp"):
        frames[0].save(buf, format="WEBP", save_all=True, append_images=frames[1:], duration=duration_ms, loop=0,
                       quality=70, method=4)
        return buf.getvalue(), "image/webp"
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)
    return buf.getvalue(), "image/gif"
