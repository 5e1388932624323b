"""The plan to validate: trajectory.parquet and stage_contacts.parquet of the transitions stage.

Reads and checks both files (schemas/transitions.py), and answers what the
simulation and the criteria ask of the plan: the posture at any instant
(joints and base position interpolated linearly, the base orientation by
normalised linear interpolation, which at 100 Hz equals slerp to far below
a microradian), the planned contact set at any instant, and per stage the
instant in the middle of its hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mcplan.errors import InputError
from schemas import BASE_COLUMNS, LINKS
from schemas.transitions import STAGE_CONTACT_COLUMNS, SURFACES, TRAJECTORY_COLUMNS


@dataclass
class PlannedContact:
    contact_stage: int
    link: str
    surface: str
    point: np.ndarray   # (3,) m, robot obstacle frame
    normal: np.ndarray  # (3,) outward surface normal


@dataclass
class Plan:
    time_s: np.ndarray          # (T,) strictly increasing, from the plan's own axis
    contact_stage: np.ndarray   # (T,) int
    phase: np.ndarray           # (T,) str
    active: np.ndarray          # (T, L) bool: link in the planned contact set
    base: np.ndarray            # (T, 7) x, y, z, qw, qx, qy, qz
    joints: np.ndarray          # (T, J) rad, in joint_names order
    joint_names: list[str]
    contacts: list[PlannedContact]

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    def _sample_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the last plan sample at or before each instant (clamped to the plan)."""
        return np.clip(np.searchsorted(self.time_s, t, side="right") - 1, 0, len(self.time_s) - 1)

    def joints_at(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.time_s, self.joints[:, j]) for j in range(self.joints.shape[1])],
                        axis=1)

    def base_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Planned base position (n, 3) and orientation (n, 4, w,x,y,z) at the instants t."""
        t = np.asarray(t, dtype=float)
        pos = np.stack([np.interp(t, self.time_s, self.base[:, k]) for k in range(3)], axis=1)
        quat = np.stack([np.interp(t, self.time_s, self.base[:, k]) for k in range(3, 7)], axis=1)
        return pos, quat / np.linalg.norm(quat, axis=1, keepdims=True)

    def contact_stage_at(self, t: np.ndarray) -> np.ndarray:
        return self.contact_stage[self._sample_index(t)]

    def phase_at(self, t: np.ndarray) -> np.ndarray:
        return self.phase[self._sample_index(t)]

    def active_at(self, t: np.ndarray) -> np.ndarray:
        return self.active[self._sample_index(t)]

    def q_at(self, robot, t: float) -> np.ndarray:
        """The Pinocchio configuration of the plan at instant t (the interpolation of joints_at and base_at)."""
        k = int(np.clip(np.searchsorted(self.time_s, t, side="right") - 1, 0, len(self.time_s) - 2))
        w = float(np.clip((t - self.time_s[k]) / (self.time_s[k + 1] - self.time_s[k]), 0.0, 1.0))
        base = (1.0 - w) * self.base[k] + w * self.base[k + 1]
        joints = (1.0 - w) * self.joints[k] + w * self.joints[k + 1]
        return robot.q_from_joints(base[:3], base[3:] / np.linalg.norm(base[3:]), joints)

    def contacts_of(self, stage: int) -> list[PlannedContact]:
        return [c for c in self.contacts if c.contact_stage == stage]

    def active_contacts_at(self, t: float) -> dict[str, PlannedContact]:
        """The planned contact of every link active at instant t (its stage's, or the previous stage's: a
        contact being made belongs to the stage it leads to)."""
        instant = np.array([t])
        stage = int(self.contact_stage_at(instant)[0])
        known = {c.link: c for c in self.contacts_of(stage - 1)}
        known.update({c.link: c for c in self.contacts_of(stage)})
        return {link: known[link] for link, on in zip(LINKS, self.active_at(instant)[0]) if on and link in known}

    def mid_hold_time(self, stage: int) -> float:
        """The middle of the stage's hold phase (of all its samples if it has no hold)."""
        rows = (self.contact_stage == stage) & (self.phase == "hold")
        if not rows.any():
            rows = self.contact_stage == stage
        if not rows.any():
            return float("nan")
        times = self.time_s[rows]
        return float(0.5 * (times[0] + times[-1]))


def _read_table(path: Path, required) -> pa.Table:
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read Parquet: {exc}", file=path) from None
    missing = [c for c in required if c not in table.column_names]
    if missing:
        raise InputError(f"missing columns {missing}", file=path)
    return table


def _finite(values: np.ndarray, path: Path, what: str) -> None:
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1) if values.ndim == 2 else ~np.isfinite(values))
    if len(bad):
        raise InputError(f"{what} is not finite", file=path, frame=int(bad[0]))


def read_trajectory(path: Path, joint_names: list[str]) -> dict:
    table = _read_table(path, (*TRAJECTORY_COLUMNS, *BASE_COLUMNS, *joint_names))
    if table.num_rows < 2:
        raise InputError("the trajectory needs at least two samples", file=path)
    time_s = np.asarray(table.column("time_s").to_numpy(), dtype=float)
    _finite(time_s, path, "time_s")
    steps = np.diff(time_s)
    if (steps <= 0).any():
        raise InputError("time_s must increase strictly", file=path, frame=int(np.flatnonzero(steps <= 0)[0]) + 1)
    base = np.stack([np.asarray(table.column(c).to_numpy(), dtype=float) for c in BASE_COLUMNS], axis=1)
    joints = np.stack([np.asarray(table.column(c).to_numpy(), dtype=float) for c in joint_names], axis=1)
    _finite(base, path, "the base pose")
    _finite(joints, path, "a joint angle")
    norms = np.linalg.norm(base[:, 3:], axis=1)
    if (norms < 1e-6).any():
        raise InputError("base quaternion of zero length", file=path, frame=int(np.argmax(norms < 1e-6)))
    base[:, 3:] /= norms[:, None]
    for row in range(1, len(base)):  # q and -q are one rotation: keep neighbours on one side for interpolation
        if base[row, 3:] @ base[row - 1, 3:] < 0:
            base[row, 3:] *= -1.0
    contact_sets = table.column("contacts").to_pylist()
    active = np.zeros((table.num_rows, len(LINKS)), dtype=bool)
    for row, links in enumerate(contact_sets):
        unknown = sorted(set(links or ()) - set(LINKS))
        if unknown:
            raise InputError(f"unknown contact links {unknown}", file=path, frame=row)
        for link in links or ():
            active[row, LINKS.index(link)] = True
    return {"time_s": time_s, "contact_stage": np.asarray(table.column("contact_stage").to_numpy(), dtype=int),
            "phase": np.asarray(table.column("phase").to_pylist(), dtype=object), "active": active,
            "base": base, "joints": joints}


def read_stage_contacts(path: Path) -> list[PlannedContact]:
    table = _read_table(path, STAGE_CONTACT_COLUMNS)
    contacts = []
    for row, rec in enumerate(table.to_pylist()):
        if rec["link"] not in LINKS:
            raise InputError(f"unknown contact link {rec['link']!r}", file=path, frame=row)
        if rec["surface"] not in SURFACES:
            raise InputError(f"unknown surface {rec['surface']!r} (one of {', '.join(SURFACES)})", file=path,
                             frame=row)
        point = np.array([rec["x"], rec["y"], rec["z"]], dtype=float)
        normal = np.array([rec["nx"], rec["ny"], rec["nz"]], dtype=float)
        if not (np.isfinite(point).all() and np.isfinite(normal).all()):
            raise InputError("contact point or normal is not finite", file=path, frame=row)
        contacts.append(PlannedContact(int(rec["contact_stage"]), rec["link"], rec["surface"], point, normal))
    return contacts


def load_plan(trajectory_path: Path, stage_contacts_path: Path, joint_names: list[str]) -> Plan:
    traj = read_trajectory(Path(trajectory_path), joint_names)
    contacts = read_stage_contacts(Path(stage_contacts_path))
    plan = Plan(contacts=contacts, joint_names=list(joint_names), **traj)
    for stage in sorted({c.contact_stage for c in contacts}):
        if not (plan.contact_stage == stage).any():
            raise InputError(f"stage {stage} has planned contacts but no trajectory samples",
                             file=stage_contacts_path)
    return plan
