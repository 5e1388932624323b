"""The report's pictures: COMAN at every contact stage as planned and as simulated, the demonstrator beside it,
the simulated run as a short animation, and the frame where a failed plan first fails.

Each function reads artifact tables and draws them with mcplan.render; nothing here runs a stage.

- plan: postures.parquet's stage posture (base and joints), its contact points (spheres coloured by link)
  and the contact forces of its static equilibrium (arrows, report.force_arrow_m_per_n);
- physics: sim.parquet at the stage's mid-hold (validation.json's ``contact_stages[].time_s``), each
  touching link's normal force as an arrow along its planned surface's normal;
- demonstration: the ingested Xsens segments at the middle of the demonstrated contact stage as a stick
  figure (bones parent to child origin), its contact points, in the demonstrator's own obstacle; the
  camera's distance is scaled by the demonstrator's pelvis height over COMAN's so both fill the picture alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mcplan import render
from mcplan.render import LINK_RGBA, Marker, View
from schemas import LINKS

SURFACE_NORMALS = {"floor": (0.0, 0.0, 1.0), "obstacle_top": (0.0, 0.0, 1.0), "obstacle_front": (-1.0, 0.0, 0.0)}


@dataclass
class Picture:
    """One scene from every view: PNG bytes per view name, and what it shows."""
    contact_stage: int | None
    caption: str
    png: dict[str, bytes] = field(default_factory=dict)


def _finite(row, columns) -> bool:
    return all(c in row.index and np.isfinite(row[c]) for c in columns)


def _point(row, group: str, link: str) -> np.ndarray | None:
    columns = [f"{group}_{link}_{a}" for a in "xyz"]
    return np.array([row[c] for c in columns], float) if _finite(row, columns) else None


def plan_markers(row, params: dict) -> list[Marker]:
    """A stage posture's contact points (achieved, else target) and its equilibrium's contact forces."""
    radius, scale = float(params["contact_point_radius_m"]), float(params["force_arrow_m_per_n"])
    markers = []
    for link in LINKS:
        point = _point(row, "achieved", link)
        point = _point(row, "target", link) if point is None else point
        if point is None:
            continue
        markers.append(Marker("sphere", tuple(point), size=radius, rgba=LINK_RGBA[link]))
        force = _point(row, "force", link)
        if force is not None and np.linalg.norm(force) > 0.5:
            markers.append(Marker("arrow", tuple(point), tuple(point + scale * force), size=0.01))
    return markers


def _caption_plan(row) -> str:
    contacts = " ".join(row["contacts"])
    return f"C{int(row['contact_stage'])}: {contacts} · margin {float(row['stability_margin_n']):.0f} N"


def plan_pictures(renderer: render.Renderer, scene, postures: pd.DataFrame, views: list[View],
                  params: dict) -> list[Picture]:
    out = []
    for _, row in postures.iterrows():
        qpos = render.robot_qpos(scene, row)
        lookat = [row["base_x"], row["base_y"], row["base_z"]]
        markers = plan_markers(row, params)
        picture = Picture(int(row["contact_stage"]), _caption_plan(row))
        for view in views:
            picture.png[view.name] = render.png(renderer.render(qpos, view, lookat, markers))
        out.append(picture)
    return out


def sim_row_at(sim: pd.DataFrame, t: float) -> pd.Series:
    """The logged sample closest to time t."""
    times = sim["time_s"].to_numpy()
    return sim.iloc[int(np.argmin(np.abs(times - t)))]


def sim_markers(scene, data, row, surfaces: dict[str, str], params: dict) -> list[Marker]:
    """Each touching link's simulated normal force as an arrow from its contact frame along its surface's normal
    (``surfaces``: link -> planned surface; +z where the plan names none)."""
    scale, radius = float(params["force_arrow_m_per_n"]), float(params["contact_point_radius_m"])
    markers = []
    for link, contact in scene.robot.contact_links.items():
        force = float(row.get(f"force_{link}_n", 0.0))
        if not force > 0.5:
            continue
        point = np.array(data.site(contact.frame).xpos, float)
        normal = np.array(SURFACE_NORMALS.get(surfaces.get(link, "floor"), (0.0, 0.0, 1.0)))
        markers.append(Marker("sphere", tuple(point), size=radius, rgba=LINK_RGBA[link]))
        markers.append(Marker("arrow", tuple(point), tuple(point + scale * force * normal), size=0.01))
    return markers


def _surfaces_at(validation: dict, t: float) -> dict[str, str]:
    """link -> planned surface of the last validated mid-hold at or before t (the first one before it)."""
    entries = validation.get("contact_stages") or []
    before = [e for e in entries if e["time_s"] <= t] or entries[:1]
    return {c["link"]: c["surface"] for c in (before[-1]["contacts"] if before else [])}


def sim_picture(renderer: render.Renderer, scene, sim: pd.DataFrame, t: float, validation: dict,
                views: list[View], params: dict, caption: str, contact_stage: int | None = None) -> Picture:
    """The simulated robot at the logged sample closest to t, from every view."""
    row = sim_row_at(sim, t)
    qpos = render.robot_qpos(scene, row)
    surfaces = _surfaces_at(validation, t)
    markers = lambda data: sim_markers(scene, data, row, surfaces, params)  # noqa: E731 - on the posed robot
    lookat = [row["base_x"], row["base_y"], row["base_z"]]
    picture = Picture(contact_stage, caption)
    for view in views:
        picture.png[view.name] = render.png(renderer.render(qpos, view, lookat, markers))
    return picture


def sim_pictures(renderer, scene, sim: pd.DataFrame, validation: dict, views, params) -> list[Picture]:
    """Every validated contact stage at its mid-hold."""
    out = []
    for entry in validation.get("contact_stages") or []:
        forces = ", ".join(f"{c['link']} {c['force_n']:.0f} N" for c in entry["contacts"])
        state = "held" if entry.get("passed") else "FAILED"
        caption = f"C{entry['contact_stage']} at t = {entry['time_s']:.1f} s: {state} · {forces}"
        out.append(sim_picture(renderer, scene, sim, float(entry["time_s"]), validation, views, params, caption,
                               int(entry["contact_stage"])))
    return out


def preview(scene, sim: pd.DataFrame, params: dict) -> tuple[bytes, str]:
    """A short animation of the whole simulated run (three-quarter view, following the pelvis)."""
    width, height = (int(v) for v in params["preview_size"])
    view = render.views(params)[-1]
    times = np.linspace(float(sim["time_s"].iloc[0]), float(sim["time_s"].iloc[-1]), int(params["preview_frames"]))
    frames = []
    with render.Renderer(scene.model, width, height, "the report's preview") as renderer:
        for t in times:
            row = sim_row_at(sim, t)
            frames.append(renderer.render(render.robot_qpos(scene, row), view,
                                          [row["base_x"], row["base_y"], row["base_z"]], caption=f"t = {t:5.1f} s"))
    return render.animation(frames, float(params["preview_fps"]))


# -- the demonstrator ------------------------------------------------------------------------------------------

def bones(segments: pd.DataFrame, parents: dict[str, str]) -> list[tuple[str, str]]:
    """(parent, child) segment pairs whose origins the table has."""
    have = {c[:-2] for c in segments.columns if c.endswith("_x")}
    return [(parent, child) for child, parent in parents.items() if child in have and parent in have]


def human_markers(row, pairs, points: pd.DataFrame, params: dict) -> list[Marker]:
    radius = float(params["bone_radius_m"])
    markers = []
    for parent, child in pairs:
        a = np.array([row[f"{parent}_{k}"] for k in "xyz"], float)
        b = np.array([row[f"{child}_{k}"] for k in "xyz"], float)
        if np.isfinite(a).all() and np.isfinite(b).all() and np.linalg.norm(b - a) > 1e-6:
            markers.append(Marker("capsule", tuple(a), tuple(b), size=radius, rgba=render.BONE_RGBA))
    for _, p in points.iterrows():
        markers.append(Marker("sphere", (p["x"], p["y"], p["z"]), size=1.4 * radius,
                              rgba=LINK_RGBA.get(p["link"], render.ARROW_RGBA)))
    return markers


def human_pictures(segments: pd.DataFrame, contact_stages: pd.DataFrame, contact_points: pd.DataFrame | None,
                   obstacle_size, parents: dict[str, str], views: list[View], distance_scale: float,
                   params: dict) -> list[Picture]:
    """The demonstrator at the middle of every demonstrated contact stage, as a stick figure."""
    width, height = (int(v) for v in params["image_size"])
    pairs = bones(segments, parents)
    times = segments["time_s"].to_numpy()
    out = []
    with render.Renderer(render.world_model(obstacle_size), width, height, "the report's pictures") as renderer:
        for _, stage in contact_stages.iterrows():
            index = int(stage["contact_stage"])
            row = segments.iloc[int(np.argmin(np.abs(times - 0.5 * (stage["t_start"] + stage["t_end"]))))]
            points = (contact_points[contact_points["contact_stage"] == index] if contact_points is not None
                      else pd.DataFrame(columns=["x", "y", "z", "link"]))
            markers = human_markers(row, pairs, points, params)
            lookat = [row["Pelvis_x"], row["Pelvis_y"], row["Pelvis_z"]]
            picture = Picture(index, f"C{index}: {' '.join(stage['contacts'])} "
                                     f"({stage['t_start']:.1f}–{stage['t_end']:.1f} s)")
            for view in views:
                picture.png[view.name] = render.png(renderer.render(None, view.scaled(distance_scale), lookat,
                                                                    markers))
            out.append(picture)
    return out
