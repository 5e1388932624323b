"""Small MVNX / Motive CSV files with a known truth, written the way the real exporters write them.

A rigid-bodied "skeleton" (the 23 Xsens segment names) moves smoothly; skin
markers ride on four segments at fixed offsets; the table carries three
markers.  The OptiTrack clock starts ``clock_offset_s`` after the Xsens one,
the Xsens world is yawed and shifted from the obstacle frame, and Motive's
world is Y-up in millimetres — everything the ingest stage must undo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

SEGMENTS = ["Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "RightShoulder", "RightUpperArm", "RightForeArm",
            "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand", "RightUpperLeg",
            "RightLowerLeg", "RightFoot", "RightToe", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe"]
JOINTS = [f"j{a}_{b}" for a, b in zip(SEGMENTS[:-1], SEGMENTS[1:])]  # 22 names; only their count matters here
MARKER_SEGMENTS = {"LHand": "LeftHand", "RHand": "RightHand", "LKnee": "LeftLowerLeg", "RElbow": "RightForeArm",
                   "LFoot": "LeftFoot"}
TABLE = {"TableCorner": [0.0, 1.9, 0.65], "TableA": [0.0, -1.4, 0.65], "TableB": [0.7, 1.9, 0.65]}
Y_UP_FROM_Z_UP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # inverse of (x,y,z) -> (x,-z,y)


@dataclass
class Truth:
    clock_offset_s: float
    xsens_yaw_deg: float
    xsens_translation: np.ndarray
    marker_offsets: dict
    markers_obstacle: dict = field(default_factory=dict)   # name -> (n, 3) noise-free, obstacle frame
    optitrack_time_s: np.ndarray | None = None
    gaps: dict = field(default_factory=dict)                 # name -> list of (start, stop) frames


class Motion:
    """Smooth, non-periodic segment poses in the Xsens world as functions of Xsens time."""

    def __init__(self, seed: int):
        rng = np.random.default_rng(seed)
        n = len(SEGMENTS)
        self.base = rng.uniform(-0.3, 0.3, (n, 3)) + np.array([0.0, 0.0, 1.0])
        self.freq = rng.uniform(0.15, 1.2, (n, 6, 3))
        self.phase = rng.uniform(0, 2 * np.pi, (n, 6, 3))
        self.amp = rng.uniform(0.03, 0.15, (n, 3)) / 3
        self.rot_amp = rng.uniform(0.2, 0.6, (n, 3)) / 3

    def pose(self, t: np.ndarray):
        t = np.asarray(t, dtype=float)[:, None, None, None]
        waves = np.sin(2 * np.pi * self.freq[None] * t + self.phase[None]).sum(axis=2)  # (n_t, n_seg, 3)
        pos = self.base[None] + self.amp[None] * waves
        rotvec = self.rot_amp[None] * np.roll(waves, 1, axis=2)
        quat = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_quat()[:, [3, 0, 1, 2]]
        return pos, quat.reshape(len(t), len(SEGMENTS), 4)


def write_mvnx(path: Path, *, n_frames=600, rate=100.0, seed=1, yaw_deg=14.0, translation=(-0.95, 0.13, 0.0),
               namespace=True, declaration=True, version="4", extra_attrs=True, streams=None,
               first_index=0, calibration=True):
    """An MVNX file whose Xsens world is (yaw, translation) away from the obstacle frame."""
    motion = Motion(seed)
    t = (first_index + np.arange(n_frames)) / rate
    pos, quat = motion.pose(t)
    angles = np.degrees(np.sin(np.outer(t, np.arange(1, 67) * 0.05)))
    streams = streams or ("orientation", "position", "velocity", "jointAngle", "centerOfMass", "footContacts")
    ns = ' xmlns="http://www.xsens.com/mvn/mvnx" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"' \
        if namespace else ""
    out = []
    if declaration:
        out.append('<?xml version="1.0" encoding="UTF-8"?>')
    out.append(f'<mvnx{ns} version="{version}">')
    out.append('\t<mvn version="2019.2.1" build="test"/>')
    out.append("\t<comment></comment>")
    extra = ' torsoColor="#ea6852" userScenario="noLevel" processingQuality="HD"' if extra_attrs else ""
    out.append(f'\t<subject label="test" frameRate="{rate:g}" segmentCount="{len(SEGMENTS)}"{extra} '
               'configuration="FullBody">')
    out.append("\t\t<segments>")
    for i, seg in enumerate(SEGMENTS):
        out.append(f'\t\t\t<segment label="{seg}" id="{i + 1}">')
        out.append(f'\t\t\t\t<points><point label="p{seg}Origin"><pos_b>0.000000 0.000000 0.000000</pos_b>'
                   f'</point><point label="p{seg}Tip"><pos_b>0.010000 0.000000 -0.100000</pos_b></point></points>')
        out.append("\t\t\t</segment>")
    out.append("\t\t</segments>")
    out.append('\t\t<sensors><sensor label="Pelvis"/><sensor label="T8"/></sensors>')
    out.append("\t\t<joints>" + "".join(f'<joint label="{j}"><connector1>a</connector1></joint>' for j in JOINTS)
               + "</joints>")
    out.append('\t\t<footContactDefinition><contactDefinition label="LeftFoot_Heel" index="0"/>'
               '<contactDefinition label="RightFoot_Heel" index="1"/></footContactDefinition>')
    out.append(f'\t\t<frames segmentCount="{len(SEGMENTS)}" sensorCount="2" jointCount="{len(JOINTS)}">')
    if calibration:
        ident = " ".join(["1.000000 0.000000 0.000000 0.000000"] * len(SEGMENTS))
        zeros = " ".join(["0.000000"] * (3 * len(SEGMENTS)))
        for kind in ("identity", "tpose", "tpose-isb"):
            out.append(f'\t\t\t<frame time="0" tc="00:00:00:00" ms="0" type="{kind}">'
                       f"<orientation>{ident}</orientation><position>{zeros}</position></frame>")
    fmt = lambda a: " ".join(f"{v:.6f}" for v in a)  # noqa: E731
    for k in range(n_frames):
        out.append(f'\t\t\t<frame time="{int(t[k] * 1000)}" index="{first_index + k}" tc="00:00:00:{k % 100:02d}" '
                   f'ms="{int(t[k] * 1000)}" type="normal">')
        body = {"orientation": fmt(quat[k].ravel()), "position": fmt(pos[k].ravel()),
                "velocity": fmt(np.zeros(3 * len(SEGMENTS))), "jointAngle": fmt(angles[k]),
                "centerOfMass": fmt(pos[k, 0]), "footContacts": "1 0"}
        for name in streams:
            out.append(f"\t\t\t\t<{name}>{body[name]}</{name}>")
        out.append("\t\t\t</frame>")
    out.append("\t\t</frames>")
    out.append("\t</subject>")
    out.append('\t<securityCode code="0"/>')
    out.append("</mvnx>")
    Path(path).write_text("\n".join(out) + "\n")
    R = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    return motion, R, np.asarray(translation, dtype=float)


def write_motive(path: Path, columns: list[tuple[str, str, str, str, str]], rows: np.ndarray, *, rate=120.0,
                 unit="Millimeters", version="1.23", timecode=False, frames=None, newline="\r\n"):
    """A Motive CSV from (Type, Name, ID, quantity, axis) columns and an (n, k) array (NaN -> blank)."""
    n = len(rows)
    frames = np.arange(n) if frames is None else frames
    meta = (f"Format Version,{version},Take Name,test,Take Notes,,Capture Frame Rate,{rate:.6f},"
            f"Export Frame Rate,{rate:.6f},Capture Start Time,2024-05-02 11.02.03.250 AM,Capture Start Frame,1200,"
            f"Total Frames in Take,{n},Total Exported Frames,{n},Rotation Type,Quaternion,Length Units,{unit},"
            "Coordinate Space,Global")
    lead = ["", ""] + ([""] if timecode else [])
    lines = [meta, ""]
    for label, k in (("Type", 0), ("Name", 1), ("ID", 2)):
        cells = ["", label] + ([""] if timecode else []) + [c[k] for c in columns]
        lines.append(",".join(cells))
    lines.append(",".join(lead + [c[3] for c in columns]))
    lines.append(",".join(["Frame", "Time (Seconds)"] + (["TimeCode"] if timecode else []) + [c[4] for c in columns]))
    for i in range(n):
        cells = [str(int(frames[i])), f"{frames[i] / rate:.6f}"]
        if timecode:
            cells.append(f"00:00:{i // 100:02d}:{i % 100:02d}")
        cells += ["" if not np.isfinite(v) else f"{v:.6f}" for v in rows[i]]
        lines.append(",".join(cells))
    Path(path).write_text(newline.join(lines) + newline, newline="")


def marker_columns(names, kind="Marker"):
    cols = []
    for i, name in enumerate(names):
        cols += [(kind, name, str(i + 1), "Position", a) for a in "XYZ"]
    return cols


def write_demo(folder: Path, *, seed=3, clock_offset_s=0.437, xsens_rate=100.0, optitrack_rate=120.0,
               duration_s=8.0, noise_m=0.001, with_xsens=True, with_optitrack=True, body_markers=True,
               mvnx_streams=None) -> Truth:
    """A demo folder (xsens.mvnx, optitrack.csv, scene.yaml) with the truth returned."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    yaw_deg, translation = 13.1, np.array([-0.94, 0.125, 0.004])
    n_x = int(duration_s * xsens_rate)
    motion, R_x, t_x = write_mvnx(folder / "xsens.mvnx", n_frames=n_x, rate=xsens_rate, seed=seed,
                                  yaw_deg=yaw_deg, translation=translation, streams=mvnx_streams)
    if not with_xsens:
        (folder / "xsens.mvnx").unlink()
    rng = np.random.default_rng(seed + 100)
    offsets = {m: rng.uniform(-0.03, 0.03, 3) for m in MARKER_SEGMENTS}
    # OptiTrack samples cover Xsens time [0.2, duration - 0.2] shifted by the clock offset
    n_o = int((duration_s - 0.6) * optitrack_rate)
    tau = np.arange(n_o) / optitrack_rate
    t_xsens = tau + clock_offset_s
    pos, quat = motion.pose(t_xsens)
    truth = Truth(clock_offset_s, yaw_deg, translation, offsets, optitrack_time_s=tau)
    for marker, seg in MARKER_SEGMENTS.items():
        k = SEGMENTS.index(seg)
        rot = Rotation.from_quat(quat[:, k][:, [1, 2, 3, 0]])
        world = pos[:, k] + rot.apply(offsets[marker])
        truth.markers_obstacle[marker] = world @ R_x.T + t_x
    for name, p in TABLE.items():
        truth.markers_obstacle[name] = np.tile(p, (n_o, 1))
    # obstacle frame -> Motive Z-up world (some yaw and shift) -> Motive Y-up millimetres
    R_w = Rotation.from_euler("z", -31.0, degrees=True).as_matrix()
    t_w = np.array([1.2, -0.4, 0.0])
    names = (list(MARKER_SEGMENTS) if body_markers else []) + list(TABLE)
    data = []
    for name in names:
        zup = (truth.markers_obstacle[name] - t_w) @ R_w  # so that p_obs = R_w @ zup + t_w
        noisy = zup + rng.normal(0, noise_m, zup.shape)
        data.append(noisy @ Y_UP_FROM_Z_UP.T * 1000.0)
    data = np.concatenate(data, axis=1)
    gaps = {"LHand": [(50, 55), (300, 400)], "RElbow": [(120, 130)], "LFoot": [(0, 4)]}
    for name, runs in gaps.items():
        if name not in names:
            continue
        j = names.index(name)
        for a, b in runs:
            data[a:b, 3 * j:3 * j + 3] = np.nan
    truth.gaps = gaps
    if with_optitrack:
        write_motive(folder / "optitrack.csv", marker_columns(names), data, rate=optitrack_rate)
    scene = {"human": {"body_height": 1.75,
                       "obstacle": {"size": [0.8, 3.8, 0.65], "markers": list(TABLE),
                                    "corner_marker_position": TABLE["TableCorner"]},
                       "optitrack": {"up_axis": "y"},
                       "xsens_to_obstacle": {"translation": [-0.9, 0.1, 0.0], "yaw_deg": 12.0}},
             "robot": {"obstacle": {"size": [0.8, 1.2, 0.25]}, "start_distance": 0.22}}
    (folder / "scene.yaml").write_text(yaml.safe_dump(scene, sort_keys=False))
    return truth
