"""Generate one synthetic demonstration folder: xsens.mvnx, optitrack.csv, scene.yaml and truth/.

Everything random comes from one ``numpy.random.default_rng(seed)``, drawn in
a fixed order, and no wall-clock time enters any file: the same arguments
give byte-identical files.
"""

from __future__ import annotations

import datetime as dt
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml
from scipy.spatial.transform import Rotation

from mcplan.errors import InputError
from mcplan.synth import truth as truth_files
from mcplan.synth.frames import (draw_motive_transform, draw_xsens_transform, motive_transform_matrix,
                                 xsens_rotation)
from mcplan.synth.choreography import (LINKS, key_order, keyframes, nominal_duration, stage_contacts, stage_times,
                                      timeline)
from mcplan.synth.geometry import TableScene
from mcplan.synth.motion import MotionBuilder
from mcplan.synth.mvnx import write_mvnx
from mcplan.synth.optitrack import occlusion_mask, write_motive_csv
from mcplan.synth.skeleton import SEGMENTS, build_skeleton
from mcplan.synth.styles import DEFAULT_STYLE, get_style
# link -> skin marker (DESIGN: back of each hand, each olecranon, each patella, each foot)
SKIN_MARKERS = {"LHand": "LHandBack", "RHand": "RHandBack", "LElbow": "LOlecranon", "RElbow": "ROlecranon",
                "LKnee": "LPatella", "RKnee": "RPatella", "LFoot": "LHeel", "RFoot": "RHeel"}
TABLE_MARKERS = ("TableCorner", "TableA", "TableB")
LONG_GAP_LINK = "LElbow"


def table_marker_positions(size) -> dict:
    """Three markers on the table top's corners: near-left (the known one), near-right, far-left."""
    d, w, h = (float(v) for v in size)
    return {"TableCorner": [0.0, w / 2, h], "TableA": [0.0, -w / 2, h], "TableB": [d, w / 2, h]}


DEMO_ENTRIES = {"xsens.mvnx", "optitrack.csv", "scene.yaml", "truth"}   # what synth writes, nothing else


def generate(out_dir, *, seed: int, body_height: float, table, params: dict, style: str = DEFAULT_STYLE,
             real_skeleton: bool = False) -> dict:
    """Write a demo folder atomically; returns a short summary (frame counts, stage times)."""
    out_dir = Path(out_dir)
    if out_dir.exists():
        foreign = sorted(p.name for p in out_dir.iterdir() if p.name not in DEMO_ENTRIES) \
            if out_dir.is_dir() else [out_dir.name]
        if foreign:   # never delete what is not a demo
            raise InputError(f"refusing to replace: not a demo folder (contains {', '.join(foreign[:3])})",
                             file=out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        summary = _generate_into(tmp, seed, body_height, table, params, get_style(style), real_skeleton)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.chmod(0o755)   # mkdtemp makes it private
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def _generate_into(folder: Path, seed, body_height, table, p, style, real_skeleton) -> dict:
    # random draws in a fixed order: Xsens world, Motive world, marker noise, gaps
    rng = np.random.default_rng(seed)
    sk = build_skeleton(body_height, hands=style.hands, real=real_skeleton)
    scene = TableScene(*table)
    keys = keyframes(body_height, table, style, rolling_fists=real_skeleton and style.hands == "fist",
                     real_knees=real_skeleton)
    phases = timeline(p["phase_s"], p["duration_s"], style)
    stages = stage_times(phases)
    contact_sets = stage_contacts(style)
    motion = _solve_motion(sk, scene, keys, key_order(style), phases, stages, contact_sets,
                           p, nominal_duration(p["phase_s"], style))
    xsens_T = draw_xsens_transform(rng, p)
    motive_T = draw_motive_transform(rng)
    t_end = phases[-1].t1

    xs = _xsens_part(folder / "xsens.mvnx", sk, scene, motion, t_end, xsens_T, seed, p)
    ot = _optitrack_part(folder / "optitrack.csv", motion, rng, table, stages, contact_sets, t_end,
                         motive_T, seed, p)
    _write_scene(folder / "scene.yaml", body_height, table, p)
    truth_dir = folder / "truth"
    truth_dir.mkdir()
    truth_files.write_all(
        truth_dir, sk=sk, keys=keys, stages=stages, contact_sets=contact_sets, t_x=xs["t"],
        poses_x=xs["poses"], distances=xs["distances"], t_o=ot["t"], names=ot["names"],
        true_xyz=ot["true_xyz"], visible=ot["visible"], offset=float(p["clock_offset_s"]),
        xsens_T=xsens_T, motive_T=motive_T, skin_markers=SKIN_MARKERS, seed=seed,
        body_height=body_height, table=table)
    return {"xsens_frames": len(xs["t"]), "optitrack_frames": len(ot["t"]), "duration_s": t_end,
            "stages": [(round(a, 3), round(b, 3)) for a, b in stages]}


def _solve_motion(sk, scene, keys, order, phases, stages, contact_sets, p, nominal) -> "Motion":
    """Keyframe postures, then the IK grid of the whole climb."""
    def contacts_at(t):
        for (a, b), links in zip(stages, contact_sets):
            if a - 1e-9 <= t < b - 1e-9:
                return links
        return contact_sets[-1]

    builder = MotionBuilder(sk, scene, p, speed_scale=nominal / (p["duration_s"] or nominal))
    q_keys = builder.solve_keyframes(keys, order)
    grid_t, grid_q = builder.trajectory(keys, q_keys, phases, contacts_at)
    return Motion(sk, grid_t, grid_q)


def _xsens_part(path, sk, scene, motion, t_end, xsens_T, seed, p) -> dict:
    """Sample the motion at the MVNX frames (Xsens clock from 0) and write xsens.mvnx."""
    rate = float(p["rate_xsens_hz"])
    t = np.arange(int(np.floor(t_end * rate + 1e-9)) + 1) / rate
    poses = motion.sample(t)
    distances = motion.contact_distances(scene, t)
    in_contact = {l: distances[l][0] <= truth_files.CONTACT_DISTANCE_M for l in LINKS}
    _write_xsens(path, sk, poses, t, in_contact, xsens_T, rate, seed)
    return {"t": t, "poses": poses, "distances": distances}


def _optitrack_part(path, motion, rng, table, stages, contact_sets, t_end, motive_T, seed, p) -> dict:
    """Markers at the Motive frames (Xsens time = OptiTrack time + clock offset), noise, gaps; the CSV."""
    rate = float(p["rate_optitrack_hz"])
    offset = float(p["clock_offset_s"])
    n = int(np.floor((t_end + p["optitrack_tail_s"] - offset) * rate + 1e-9)) + 1
    t = np.arange(n) / rate + offset
    names = [SKIN_MARKERS[l] for l in LINKS] + list(TABLE_MARKERS)
    markers_true = motion.markers(t, [SKIN_MARKERS[l] for l in LINKS])
    for m, xyz in table_marker_positions(table).items():
        markers_true[m] = np.tile(xyz, (n, 1))
    true_xyz = np.stack([markers_true[m] for m in names], axis=1)          # (N, M, 3) obstacle frame
    noisy = true_xyz + rng.normal(0.0, p["marker_noise_mm"] / 1000.0, true_xyz.shape)
    window = _long_gap_window(stages, contact_sets, t)
    visible = occlusion_mask(rng, n, names, rate, p, SKIN_MARKERS[LONG_GAP_LINK], window)
    R_mo, t_mo = motive_transform_matrix(motive_T)
    start = _date(seed, offset)
    write_motive_csv(path, names, (noisy @ R_mo.T + t_mo) * 1000.0, visible, rate,
                     take_name=f"Take {_date(seed):%Y-%m-%d %I.%M.%S %p}",
                     start_time=f"{start:%Y-%m-%d %I.%M.%S}.{start.microsecond // 1000:03d} {start:%p}",
                     start_frame=int(1000 + (seed % 9000)), seed=seed)
    return {"t": t, "names": names, "true_xyz": true_xyz, "visible": visible}


class Motion:
    """The true motion: the IK grid, linearly interpolated in joint space, held at both ends."""

    def __init__(self, sk, grid_t, grid_q):
        self.sk = sk
        self.t = grid_t
        self.q = grid_q
        self.data = sk.model.createData()

    def q_at(self, t: float) -> np.ndarray:
        t = min(max(t, self.t[0]), self.t[-1])
        i = min(int(np.searchsorted(self.t, t, side="right")) - 1, len(self.t) - 2)
        alpha = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return pin.interpolate(self.sk.model, self.q[i], self.q[i + 1], float(alpha))

    def _fk(self, t):
        pin.framesForwardKinematics(self.sk.model, self.data, self.q_at(t))
        return self.data.oMf

    def sample(self, times) -> dict:
        """Segment positions (N,23,3), rotations (N,23,3,3) and centre of mass (N,3), obstacle frame."""
        n = len(times)
        pos = np.empty((n, 23, 3))
        rot = np.empty((n, 23, 3, 3))
        com = np.empty((n, 3))
        for k, t in enumerate(times):
            q = self.q_at(t)
            pin.framesForwardKinematics(self.sk.model, self.data, q)
            for i, seg in enumerate(SEGMENTS):
                M = self.data.oMf[self.sk.frame_id[seg]]
                pos[k, i] = M.translation
                rot[k, i] = M.rotation
            com[k] = pin.centerOfMass(self.sk.model, self.data, q)
        return {"position": pos, "rotation": rot, "com": com}

    def points(self, times, named: dict) -> dict:
        out = {name: np.empty((len(times), 3)) for name in named}
        for k, t in enumerate(times):
            oMf = self._fk(t)
            for name, (seg, local) in named.items():
                M = oMf[self.sk.frame_id[seg]]
                out[name][k] = M.rotation @ local + M.translation
        return out

    def markers(self, times, names) -> dict:
        return self.points(times, {m: self.sk.markers[m] for m in names})

    def contact_distances(self, scene, times) -> dict:
        """link -> (signed distance to the nearest surface (N,), surface name per frame, points (N,3))."""
        pts = self.points(times, {l: self.sk.contact_points[l] for l in LINKS})
        out = {}
        for link, xyz in pts.items():
            d, _ = scene.distance(xyz)
            out[link] = (d, [scene.surface_of(x) for x in xyz], xyz)
        return out


def _write_xsens(path, sk, poses, t_x, in_contact, T, rate, seed):
    R_ox = xsens_rotation(T)
    t_ox = T["translation"]
    pos = (poses["position"] - t_ox) @ R_ox            # p_x = R^T (p_o - t)
    rot = np.einsum("ji,nsjk->nsik", R_ox, poses["rotation"])
    quat_xyzw = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat()
    quat = quat_xyzw[:, [3, 0, 1, 2]].reshape(len(t_x), 23, 4)
    quat *= np.where(quat[..., :1] < 0, -1.0, 1.0)     # w >= 0, as MVN writes them
    com = (poses["com"] - t_ox) @ R_ox
    feet = np.stack([in_contact["LFoot"], in_contact["LFoot"], in_contact["RFoot"], in_contact["RFoot"]], axis=1)
    identity = _identity_positions(sk)
    start = _date(seed)
    write_mvnx(path, sk, rate, start_epoch_ms=int(start.timestamp() * 1000),
               start_clock_s=start.hour * 3600 + start.minute * 60 + start.second,
               rec_date=start.strftime("%a %b %d %H:%M:%S.000 %Y"), identity=identity,
               frames={"position": pos, "orientation": quat, "foot_contacts": feet, "com": com})


def _identity_positions(sk) -> np.ndarray:
    data = sk.model.createData()
    q = sk.neutral()
    pin.framesForwardKinematics(sk.model, data, q)
    return np.array([data.oMf[sk.frame_id[s]].translation for s in SEGMENTS])


def _long_gap_window(stages, contact_sets, t_o) -> tuple[int, int]:
    """OptiTrack frame range in which the long-gap link is on the table (away from the boundaries)."""
    first = next((i for i, c in enumerate(contact_sets) if LONG_GAP_LINK in c), 2)
    a = stages[first][0] + 0.5
    b = stages[-1][1] - 0.5
    return int(np.searchsorted(t_o, a)), int(np.searchsorted(t_o, b))


def _date(seed: int, offset_s: float = 0.0) -> dt.datetime:
    """A fixed, seed-dependent recording start (never the wall clock)."""
    base = dt.datetime(2025, 3, 3, 10, 0, 0, tzinfo=dt.timezone.utc)
    return base + dt.timedelta(days=seed % 200, minutes=(seed * 7) % 300, seconds=offset_s)


def _write_scene(path, body_height, table, p):
    markers = table_marker_positions(table)
    scene = {
        "human": {
            "body_height": round(float(body_height), 3),
            "obstacle": {"size": [round(float(v), 3) for v in table],
                         "markers": list(TABLE_MARKERS),
                         "corner_marker_position": list(markers["TableCorner"]),
                         "marker_positions": {k: list(v) for k, v in markers.items()}},
            "optitrack": {"up_axis": "y"},
            "xsens_to_obstacle": {"translation": [float(v) for v in p["xsens_to_obstacle"]["translation"]],
                                  "yaw_deg": float(p["xsens_to_obstacle"]["yaw_deg"])},
            "skin_markers": dict(SKIN_MARKERS),
        },
        "robot": {"obstacle": {"size": [0.8, 1.2, float(p["robot_obstacle_height_m"])]},
                  "start_distance": 0.22},
    }
    header = ("# Synthetic demonstration written by `mcplan synth` (see truth/README.md).\n"
              "# human.xsens_to_obstacle is approximate, as a user would measure it; the true\n"
              "# transform is in truth/transforms.yaml.\n")
    Path(path).write_text(header + yaml.safe_dump(scene, sort_keys=False, default_flow_style=None))
