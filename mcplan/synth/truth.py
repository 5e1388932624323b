"""The ground truth kept beside a synthetic demonstration (truth/), for the tests of later stages."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from scipy.spatial.transform import Rotation

from mcplan.synth.choreography import LINKS
from mcplan.synth.frames import motive_transform_matrix, xsens_rotation
from mcplan.synth.geometry import SURFACE_NORMALS
from mcplan.synth.skeleton import SEGMENTS

CONTACT_DISTANCE_M = 0.002   # a link is in contact while its contact point is within this of a surface

README = """# Ground truth of this synthetic demonstration

Written by `mcplan synth` together with ../xsens.mvnx, ../optitrack.csv and
../scene.yaml.  Frames: the obstacle frame of DESIGN.md "Scene" (floor z = 0,
table x in [0, depth], y centred, top z = height), metres, radians unless
stated.  Clocks: **every time column is on the Xsens clock** (`time_s`, seconds
from the first MVNX frame); an instant at Xsens time t is at OptiTrack time
t - clock_offset_s (transforms.yaml), i.e. OptiTrack frame k is at Xsens time
k / rate_optitrack + clock_offset_s.

| file | columns / keys |
|---|---|
| stages.csv | `stage` (0..8), `t_start`, `t_end` (s, Xsens clock; a stage begins at the touchdown or release that creates it), `contacts` (links separated by `;`), `added`, `removed` (empty when none) |
| contact_points.csv | `stage`, `link`, `surface` (floor, obstacle_top, obstacle_front, ...), `x`, `y`, `z` (where the contact point rests during that stage), `nx`, `ny`, `nz` (outward surface normal) |
| contact_intervals.csv | `link`, `surface`, `t_start`, `t_end`: the intervals (Xsens frames) in which the link's contact point is within 2 mm of a surface |
| contact_distances.parquet | `time_s` (each Xsens frame), per link `<link>_distance_m` (signed distance of its contact point to the nearest surface), `<link>_surface`, `<link>_in_contact` (distance <= 2 mm), `<link>_x/_y/_z` (contact point) |
| transforms.yaml | `clock_offset_s`; `xsens_to_obstacle` (the true pose of the Xsens world in the obstacle frame: p_obstacle = R p_xsens + translation; `yaw_deg`, `translation`, `rotation` 3x3, `quaternion_wxyz`); `motive_to_obstacle` (p_obstacle = R p_motive + translation, metres; Motive is Y-up); rates, frame counts, seed |
| markers.parquet | one row per OptiTrack frame: `frame`, `time_s` (Xsens clock), per marker `<name>_x/_y/_z` (noise-free, obstacle frame) and `<name>_visible` (false where optitrack.csv has a gap) |
| segments.parquet | one row per Xsens frame: `time_s`, per segment `<Segment>_x/_y/_z` (origin) and `<Segment>_qw/_qx/_qy/_qz` (orientation), obstacle frame |
| body.csv | the body model: `kind` (sphere / contact_point / skin_point / marker), `name`, `link`, `segment`, `x`, `y`, `z` (in the segment frame), `radius` (spheres), `nx`, `ny`, `nz` (contact points: outward skin normal) |

Contact points (on the skin, in the segment frame of the Xsens skeleton):
feet on the sole under the heel centre, hands on the palm 0.04 H from the
wrist, elbows on the underside of the forearm 2.5 cm below the elbow joint,
knees on the front of the shin just below the patella.  Skin points
(body.csv `skin_point`): the other places of each link a contact detector may
find lowest (ball and toes, wrist and fingers or knuckles, the forearm's and the
shin's undersides a third of the way down); while a link is not in contact its
contact point and skin points all stay `synth.clearance_m` (6 cm) from every
surface, so no part of it rests on one unless it is in contact.  Skin markers
(optitrack.csv): LHandBack/RHandBack (back of the hand), LOlecranon/ROlecranon,
LPatella/RPatella, LHeel/RHeel, each 1-3 cm from its link's contact point;
TableCorner, TableA, TableB on the table top's corners (positions in
../scene.yaml).  The body's volume is the union of the spheres in body.csv;
no sphere enters the floor or the table by more than a few millimetres.
"""


def write_all(folder: Path, *, sk, keys, stages, contact_sets, t_x, poses_x, distances, t_o, names,
              true_xyz, visible, offset, xsens_T, motive_T, skin_markers, seed, body_height, table) -> None:
    (folder / "README.md").write_text(README)
    _stages_csv(folder / "stages.csv", stages, contact_sets)
    _contact_points_csv(folder / "contact_points.csv", keys, contact_sets)
    _intervals_csv(folder / "contact_intervals.csv", t_x, distances)
    _distances_parquet(folder / "contact_distances.parquet", t_x, distances)
    _transforms_yaml(folder / "transforms.yaml", offset, xsens_T, motive_T, seed, body_height, table,
                     len(t_x), len(t_o), t_x, t_o)
    _markers_parquet(folder / "markers.parquet", t_o, names, true_xyz, visible)
    _segments_parquet(folder / "segments.parquet", t_x, poses_x)
    _body_csv(folder / "body.csv", sk, skin_markers)


def _r(v, digits=6):
    return f"{float(v):.{digits}f}"


def _stages_csv(path, stages, contact_sets):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["stage", "t_start", "t_end", "contacts", "added", "removed"])
        previous = set()
        for i, ((a, b), links) in enumerate(zip(stages, contact_sets)):
            added = [l for l in links if l not in previous] if i else []
            removed = [l for l in LINKS if l in previous and l not in links]
            w.writerow([i, _r(a, 4), _r(b, 4), ";".join(links), ";".join(added), ";".join(removed)])
            previous = set(links)


def _contact_points_csv(path, keys, contact_sets):
    targets = {}
    for key in keys.values():
        for link, (surface, xyz) in key.contacts.items():
            targets.setdefault(link, (surface, np.asarray(xyz, float)))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["stage", "link", "surface", "x", "y", "z", "nx", "ny", "nz"])
        for i, links in enumerate(contact_sets):
            for link in links:
                surface, xyz = targets[link]
                n = SURFACE_NORMALS[surface]
                w.writerow([i, link, surface, *(_r(v) for v in xyz), *(_r(v, 1) for v in n)])


def _intervals_csv(path, t_x, distances):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["link", "surface", "t_start", "t_end"])
        for link in LINKS:
            d, surfaces, _ = distances[link]
            inside = d <= CONTACT_DISTANCE_M
            edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
            for a, b in zip(edges[::2], edges[1::2]):
                w.writerow([link, surfaces[a], _r(t_x[a], 4), _r(t_x[b - 1], 4)])


def _write_parquet(path, columns: dict, meta: dict):
    table = pa.table(columns)
    table = table.replace_schema_metadata({k: str(v) for k, v in meta.items()})
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    others = [f.name for f in table.schema if f.name not in floats]
    # byte-stream-split floats compress about twice as well as dictionary-encoded ones
    pq.write_table(table, path, compression="zstd", use_dictionary=others, use_byte_stream_split=floats)


def _distances_parquet(path, t_x, distances):
    cols = {"time_s": np.round(t_x, 6)}
    for link in LINKS:
        d, surfaces, xyz = distances[link]
        cols[f"{link}_distance_m"] = np.round(d, 6)
        cols[f"{link}_surface"] = surfaces
        cols[f"{link}_in_contact"] = d <= CONTACT_DISTANCE_M
        for i, axis in enumerate("xyz"):
            cols[f"{link}_{axis}"] = np.round(xyz[:, i], 6)
    _write_parquet(path, cols, {"clock": "xsens", "frame": "obstacle", "contact_distance_m": CONTACT_DISTANCE_M})


def _transforms_yaml(path, offset, xsens_T, motive_T, seed, body_height, table, n_x, n_o, t_x, t_o):
    R_ox = xsens_rotation(xsens_T)
    R_mo, t_mo = motive_transform_matrix(motive_T)
    R_om = R_mo.T                     # p_o = R_mo^T (p_m - t_mo)
    t_om = -R_mo.T @ t_mo

    def quat(R):
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        return [round(float(v), 9) for v in (w, x, y, z)]

    data = {
        "clock_offset_s": float(offset),
        "xsens_to_obstacle": {"translation": [round(float(v), 6) for v in xsens_T["translation"]],
                              "yaw_deg": round(float(xsens_T["yaw_deg"]), 6),
                              "rotation": [[round(float(v), 9) for v in row] for row in R_ox],
                              "quaternion_wxyz": quat(R_ox)},
        "motive_to_obstacle": {"translation": [round(float(v), 6) for v in t_om],
                               "rotation": [[round(float(v), 9) for v in row] for row in R_om],
                               "quaternion_wxyz": quat(R_om)},
        "seed": int(seed), "body_height": float(body_height), "table_size": [float(v) for v in table],
        "xsens_frames": int(n_x), "optitrack_frames": int(n_o),
        "xsens_time_span_s": [round(float(t_x[0]), 6), round(float(t_x[-1]), 6)],
        "optitrack_time_span_s_on_xsens_clock": [round(float(t_o[0]), 6), round(float(t_o[-1]), 6)],
    }
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def _markers_parquet(path, t_o, names, true_xyz, visible):
    cols = {"frame": np.arange(len(t_o), dtype=np.int64), "time_s": np.round(t_o, 6)}
    for m, name in enumerate(names):
        for i, axis in enumerate("xyz"):
            cols[f"{name}_{axis}"] = np.round(true_xyz[:, m, i], 6)
        cols[f"{name}_visible"] = visible[:, m]
    _write_parquet(path, cols, {"clock": "xsens", "frame": "obstacle", "noise": "none"})


def _segments_parquet(path, t_x, poses):
    cols = {"time_s": np.round(t_x, 6)}
    quat = Rotation.from_matrix(poses["rotation"].reshape(-1, 3, 3)).as_quat().reshape(len(t_x), 23, 4)
    quat *= np.where(quat[..., 3:] < 0, -1.0, 1.0)
    for i, seg in enumerate(SEGMENTS):
        for j, axis in enumerate("xyz"):   # float32: 0.1 micrometre at these distances
            cols[f"{seg}_{axis}"] = poses["position"][:, i, j].astype(np.float32)
        for j, comp in zip((3, 0, 1, 2), ("qw", "qx", "qy", "qz")):
            cols[f"{seg}_{comp}"] = quat[:, i, j].astype(np.float32)
    _write_parquet(path, cols, {"clock": "xsens", "frame": "obstacle"})


def _body_csv(path, sk, skin_markers):
    marker_link = {m: l for l, m in skin_markers.items()}
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["kind", "name", "link", "segment", "x", "y", "z", "radius", "nx", "ny", "nz"])
        for i, sp in enumerate(sk.spheres):
            w.writerow(["sphere", f"s{i}", "", sp.segment, *(_r(v) for v in sp.center), _r(sp.radius), "", "", ""])
        for link, (seg, local) in sk.contact_points.items():
            n = sk.contact_normals[link]
            w.writerow(["contact_point", link, link, seg, *(_r(v) for v in local), "", *(_r(v) for v in n)])
        for link, points in sk.skin_points.items():
            for i, (seg, local) in enumerate(points):
                w.writerow(["skin_point", f"{link}_skin{i}", link, seg, *(_r(v) for v in local), "", "", "", ""])
        for name, (seg, local) in sk.markers.items():
            w.writerow(["marker", name, marker_link.get(name, ""), seg, *(_r(v) for v in local), "", "", "", ""])
