"""The stage's inputs: the robot's contact stages and their optimised postures (postures.parquet).

The contact stages are the robot's (the postures stage's contact plan), not the
demonstrated ones.  Each stage becomes a `ContactStageSpec`: its contact set with the surface each link
touches, the transition into it (support Csup = Ci-1 ∩ Ci, added, removed,
recomputed from the contact sets so that they are consistent), and its
optimised posture q* as a Pinocchio configuration.  Contact positions are not
read from the postures table: the planner places every new contact where the
stage posture q* puts its contact frame (forward kinematics), so that the
motion and the held posture agree exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mcplan.errors import StageError
from schemas import BASE_COLUMNS, LINKS

STAGE = "transitions"


@dataclass
class ContactStageSpec:
    stage: int
    contacts: list[str]            # Ci, in schemas.LINKS order
    surfaces: dict[str, str]       # link -> the surface it touches
    support: list[str]             # Csup = Ci-1 ∩ Ci (stage 0: Ci)
    added: list[str]
    removed: list[str]
    q: np.ndarray                  # the optimised stage posture (Pinocchio q, nq)


def _read(path: Path, required) -> list[dict]:
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise StageError(f"cannot read {Path(path).name}: {exc}", stage=STAGE, file=path) from None
    missing = [c for c in required if c not in table.column_names]
    if missing:
        raise StageError(f"missing columns {missing}", stage=STAGE, file=path)
    return table.to_pylist()


def _ordered(links) -> list[str]:
    return [link for link in LINKS if link in set(links)]


def read_postures(path: Path, robot) -> dict[int, np.ndarray]:
    """stage -> q* from postures.parquet (base pose columns and the joint columns)."""
    rows = _read(path, ("contact_stage", *BASE_COLUMNS, *robot.joint_names))
    postures = {}
    for row in rows:
        status = str(row.get("status", "ok") or "ok")
        if status.startswith("fail"):
            raise StageError(f"C{row['contact_stage']} has no posture (status {status!r})", stage=STAGE, file=path)
        values = np.array([row[c] for c in (*BASE_COLUMNS, *robot.joint_names)], dtype=float)
        if not np.isfinite(values).all():
            raise StageError(f"C{row['contact_stage']}: posture is not finite", stage=STAGE, file=path)
        base = len(BASE_COLUMNS)
        postures[int(row["contact_stage"])] = robot.q_from_joints(values[:3], values[3:base], values[base:])
    return postures


def read_contact_stage_specs(postures_path: Path, robot) -> list[ContactStageSpec]:
    rows = sorted(_read(postures_path, ("contact_stage", "contacts", "surfaces")), key=lambda r: r["contact_stage"])
    postures = read_postures(postures_path, robot)
    specs, previous = [], None
    for row in rows:
        stage = int(row["contact_stage"])
        contacts = list(row["contacts"] or [])
        surfaces = list(row["surfaces"] or [])
        if len(surfaces) != len(contacts):
            raise StageError(f"stage {stage}: {len(contacts)} contacts but {len(surfaces)} surfaces",
                             stage=STAGE, file=postures_path)
        unknown = sorted(set(contacts) - set(LINKS))
        if unknown:
            raise StageError(f"stage {stage}: unknown contact links {unknown}", stage=STAGE, file=postures_path)
        ordered = _ordered(contacts)
        before = previous.contacts if previous else ordered
        specs.append(ContactStageSpec(stage=stage, contacts=ordered, surfaces=dict(zip(contacts, surfaces)),
                                      support=_ordered(set(before) & set(ordered)),
                                      added=_ordered(set(ordered) - set(before)),
                                      removed=_ordered(set(before) - set(ordered)), q=postures[stage]))
        previous = specs[-1]
    if not specs:
        raise StageError("no contact stages", stage=STAGE, file=postures_path)
    return specs
