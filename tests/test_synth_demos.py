"""The committed sample demos (data/raw/table_climb*): contacts, penetration, markers, consistency, size.

Everything is recomputed here from truth/segments.parquet and truth/body.csv
with a few lines of independent geometry, then compared with the raw files.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy.spatial.transform import Rotation

from helpers.synth_truth import assert_optitrack_is_noisy_truth

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
DEMOS = ["table_climb", "table_climb_small"]
NS = "{http://www.xsens.com/mvn/mvnx}"
BOUNDARY_S = 0.2


class Demo:
    def __init__(self, path: Path):
        self.path = path
        self.scene = yaml.safe_load((path / "scene.yaml").read_text())
        self.size = np.array(self.scene["human"]["obstacle"]["size"])
        self.segments = pd.read_parquet(path / "truth" / "segments.parquet")
        self.body = pd.read_csv(path / "truth" / "body.csv")
        self.stages = pd.read_csv(path / "truth" / "stages.csv", keep_default_na=False)
        self.contact_points = pd.read_csv(path / "truth" / "contact_points.csv")
        self.t = self.segments["time_s"].to_numpy()

    def world(self, segment, local) -> np.ndarray:
        s = self.segments
        pos = s[[f"{segment}_{a}" for a in "xyz"]].to_numpy()
        quat = s[[f"{segment}_{c}" for c in ("qx", "qy", "qz", "qw")]].to_numpy()
        return Rotation.from_quat(quat).apply(np.tile(local, (len(s), 1))) + pos

    def point(self, kind, name):
        row = self.body[(self.body.kind == kind) & (self.body.name == name)].iloc[0]
        return row.segment, row[["x", "y", "z"]].to_numpy(float)

    def contacts_at(self, t) -> set:
        for _, r in self.stages.iterrows():
            if r.t_start <= t < r.t_end or t == self.stages.t_end.iloc[-1] == r.t_end:
                return set(r.contacts.split(";"))
        return set()

    def near_boundary(self, t) -> np.ndarray:
        edges = np.concatenate([self.stages.t_start, self.stages.t_end])
        return np.min(np.abs(t[:, None] - edges[None, :]), axis=1) <= BOUNDARY_S


def box_distance(p, size):
    """Signed distance of points to the table box (x in [0, d], y centred, z in [0, h])."""
    lo = np.array([0.0, -size[1] / 2, 0.0])
    hi = np.array([size[0], size[1] / 2, size[2]])
    q = np.abs(p - (lo + hi) / 2) - (hi - lo) / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


def surface_distance(p, surface, size):
    if surface == "floor":
        return p[:, 2]
    if surface == "obstacle_top":
        return p[:, 2] - size[2]
    raise AssertionError(surface)


@pytest.fixture(scope="module", params=DEMOS)
def demo(request):
    return Demo(RAW / request.param)


@pytest.mark.slow  # every contact point of the full sample demos, every frame
def test_contact_points_on_their_surface_in_contact_and_clear_of_it_otherwise(demo):
    in_margin = demo.near_boundary(demo.t)
    for link in ["LFoot", "RFoot", "LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee"]:
        p = demo.world(*demo.point("contact_point", link))
        touching = np.array([link in demo.contacts_at(t) for t in demo.t])
        surface = demo.contact_points[demo.contact_points.link == link].surface.iloc[0]
        on = surface_distance(p, surface, demo.size)
        assert np.max(np.abs(on[touching])) <= 0.005, link
        nearest = np.minimum(p[:, 2], box_distance(p, demo.size))
        free = ~touching & ~in_margin
        assert free.any()
        assert np.min(nearest[free]) >= 0.02, (link, demo.t[free][np.argmin(nearest[free])])


def test_no_body_part_penetrates_floor_or_table_by_more_than_5_mm(demo):
    spheres = demo.body[demo.body.kind == "sphere"]
    worst = 0.0
    for segment, group in spheres.groupby("segment"):
        for _, sp in group.iterrows():
            c = demo.world(segment, sp[["x", "y", "z"]].to_numpy(float))
            d = np.minimum(c[:, 2], box_distance(c, demo.size)) - sp.radius
            worst = min(worst, float(d.min()))
    assert worst >= -0.005


def test_skin_markers_sit_1_to_3_cm_from_their_contact_points(demo):
    for link, marker in demo.scene["human"]["skin_markers"].items():
        seg_c, c = demo.point("contact_point", link)
        seg_m, m = demo.point("marker", marker)
        assert seg_c == seg_m
        assert 0.010 <= np.linalg.norm(c - m) <= 0.030, (link, np.linalg.norm(c - m))


def test_contact_points_of_each_stage_are_where_the_links_rest(demo):
    for _, row in demo.contact_points.iterrows():
        stage = demo.stages.iloc[int(row.stage)]
        inside = (demo.t > stage.t_start + BOUNDARY_S) & (demo.t < stage.t_end - BOUNDARY_S)
        p = demo.world(*demo.point("contact_point", row.link))[inside]
        assert np.max(np.linalg.norm(p - row[["x", "y", "z"]].to_numpy(float), axis=1)) <= 0.005


def test_mvnx_is_the_truth_seen_from_the_xsens_world(demo):
    truth = yaml.safe_load((demo.path / "truth" / "transforms.yaml").read_text())
    R = np.array(truth["xsens_to_obstacle"]["rotation"])
    t = np.array(truth["xsens_to_obstacle"]["translation"])
    frames = [f for _, f in ET.iterparse(demo.path / "xsens.mvnx") if f.tag == NS + "frame"]
    normal = [f for f in frames if f.get("type") == "normal"]
    assert len(normal) == len(demo.t)
    for k in (0, len(normal) // 2, len(normal) - 1):
        pos = np.array(normal[k].find(NS + "position").text.split(), float).reshape(23, 3)
        np.testing.assert_allclose(pos[0] @ R.T + t, demo.segments.loc[k, ["Pelvis_x", "Pelvis_y", "Pelvis_z"]],
                                   atol=2e-6)
    # the scene's approximate transform is close to, but not, the true one
    approx = demo.scene["human"]["xsens_to_obstacle"]
    assert 0 < np.linalg.norm(np.array(approx["translation"]) - t) < 0.05
    assert abs(approx["yaw_deg"] - truth["xsens_to_obstacle"]["yaw_deg"]) < 2.0


def test_optitrack_is_the_noisy_truth_on_the_offset_clock(demo):
    assert_optitrack_is_noisy_truth(demo.path)


def test_demo_folder_is_under_15_mb(demo):
    total = sum(p.stat().st_size for p in demo.path.rglob("*") if p.is_file())
    assert total < 15e6
