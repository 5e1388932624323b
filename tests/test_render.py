"""Offscreen pictures of COMAN (mcplan.render): the pixels show the robot where it stands, in the posture it has."""

from __future__ import annotations

import numpy as np
import pytest

from helpers.offscreen import needs_gl
from mcplan import render
from models import build_mujoco_scene

WIDTH, HEIGHT = 320, 240
SIDE = render.View("side", azimuth_deg=90.0, elevation_deg=-10.0, distance_m=2.4)
LOOKAT = (0.0, 0.0, 0.4)


@pytest.fixture(scope="module")
def scene():
    return build_mujoco_scene(obstacle_size=(0.8, 1.2, 0.25))


def _qpos(scene, x: float, z_lift: float = 0.0, knee: float | None = None) -> np.ndarray:
    """COMAN's home posture with its base moved to x (and lifted), optionally with both knees bent to ``knee``."""
    q = scene.robot.home_q()
    q[0], q[2] = x, q[2] + z_lift
    if knee is not None:
        for name in ("LKneeSag", "RKneeSag"):
            q[scene.robot.q_index[name]] = knee
    scene.set_qpos_from_pin(q)
    return scene.data.qpos.copy()


def _project(renderer: render.Renderer, points: np.ndarray) -> np.ndarray:
    """Pixel (column, row from the top) of world points, from the camera MuJoCo rendered the last image with."""
    cam = renderer.scene.camera[0]
    forward, up = np.array(cam.forward), np.array(cam.up)
    right = np.cross(forward, up)
    rel = points - np.array(cam.pos)
    depth = rel @ forward
    u = cam.frustum_near * (rel @ right) / depth
    v = cam.frustum_near * (rel @ up) / depth
    half_height = 0.5 * (cam.frustum_top - cam.frustum_bottom)
    half_width = half_height * renderer.width / renderer.height
    column = renderer.width / 2 * (1 + (u - cam.frustum_center) / half_width)
    row = renderer.height * (1 - (v - cam.frustum_bottom) / (cam.frustum_top - cam.frustum_bottom))
    return np.stack([column, row], axis=1)


def _robot_pixels(image: np.ndarray, background: np.ndarray) -> np.ndarray:
    return np.abs(image.astype(int) - background.astype(int)).max(axis=2) > 25


def _body_centres(scene, renderer) -> np.ndarray:
    return np.array(renderer.data.xpos[1:])  # every body but the world, after the render's kinematics


@needs_gl
def test_the_robot_appears_where_its_bodies_project_and_moves_up_onto_the_obstacle(scene):
    model = render.robot_model(scene)
    with render.Renderer(model, WIDTH, HEIGHT) as renderer:
        background = renderer.render(_qpos(scene, x=-50.0), SIDE, LOOKAT)   # the robot far out of view
        on_floor = renderer.render(_qpos(scene, x=-0.45), SIDE, LOOKAT)
        floor_bodies = _project(renderer, _body_centres(scene, renderer))
        on_top = renderer.render(_qpos(scene, x=0.35, z_lift=0.25), SIDE, LOOKAT)
        top_bodies = _project(renderer, _body_centres(scene, renderer))

    for image, bodies in ((on_floor, floor_bodies), (on_top, top_bodies)):
        mask = _robot_pixels(image, background)
        assert 1500 < mask.sum() < 0.5 * WIDTH * HEIGHT   # a robot-sized silhouette, not a changed picture
        columns, rows = np.round(bodies).astype(int).T
        inside = (columns >= 0) & (columns < WIDTH) & (rows >= 0) & (rows < HEIGHT)
        assert inside.all()
        assert mask[rows, columns].mean() > 0.9            # the silhouette covers the bodies' centres
        mask_rows, mask_columns = np.nonzero(mask)
        # and stays within the bodies' extent, widened by the shapes' radii (~25 px at this distance)
        assert mask_columns.min() > columns.min() - 30 and mask_columns.max() < columns.max() + 30
        assert mask_rows.min() > rows.min() - 30 and mask_rows.max() < rows.max() + 30

    # on the obstacle the silhouette sits 0.25 m higher and 0.8 m further along x, as the camera projects it
    shift = _robot_pixels(on_top, background).nonzero()[0].mean() - _robot_pixels(on_floor, background).nonzero()[0].mean()
    expected = top_bodies[:, 1].mean() - floor_bodies[:, 1].mean()
    assert expected < -20 and shift == pytest.approx(expected, abs=8)
    # where it stands on the obstacle, the obstacle's own pixels changed
    feet = top_bodies[np.argsort(top_bodies[:, 1])[-2:]]  # the two lowest body centres on screen
    column, row = np.round(feet.mean(axis=0)).astype(int)
    assert _robot_pixels(on_top, background)[row - 3:row + 4, column - 3:column + 4].any()


@needs_gl
def test_two_postures_give_two_pictures_and_one_posture_the_same_picture(scene):
    with render.Renderer(render.robot_model(scene), WIDTH, HEIGHT) as renderer:
        straight = renderer.render(_qpos(scene, x=-0.45), SIDE, LOOKAT)
        again = renderer.render(_qpos(scene, x=-0.45), SIDE, LOOKAT)
        bent = renderer.render(_qpos(scene, x=-0.45, knee=1.6), SIDE, LOOKAT)
    assert np.array_equal(straight, again)
    changed = np.abs(straight.astype(int) - bent.astype(int)).max(axis=2) > 25
    assert changed.sum() > 300


@needs_gl
def test_markers_are_drawn_in_their_colour_where_they_are(scene):
    with render.Renderer(render.robot_model(scene), WIDTH, HEIGHT) as renderer:
        background = renderer.render(_qpos(scene, x=-50.0), SIDE, LOOKAT)
        point = np.array([0.3, 0.0, 0.3])
        marked = renderer.render(_qpos(scene, x=-50.0), SIDE, LOOKAT,
                                 [render.Marker("sphere", tuple(point), size=0.05, rgba=(1.0, 0.0, 0.0, 1.0))])
        column, row = np.round(_project(renderer, point[None])[0]).astype(int)
    assert _robot_pixels(marked, background).sum() > 100
    r, g, b = marked[row, column].astype(int)
    assert r > 120 and g < 80 and b < 80                      # red, under the head light


def test_an_unusable_opengl_choice_names_the_variable(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    with pytest.raises(render.OffscreenUnavailable, match="MUJOCO_GL must be one of egl, osmesa"):
        render.gl_context(8, 8, "the report's pictures")
