"""postures.parquet and postures.mcap from the solved stages (column contract in schemas/postures.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio as pin
import pyarrow as pa

import schemas.postures as S
from mcplan.mcap_io import FoxgloveMcapWriter, color, frame_transform, pose, stamp, vec3
from schemas import BASE_COLUMNS, LINKS
from stages.contacts.report import SHORT
from stages.postures.geometry import FEET


def link_forces(report, links) -> dict[str, np.ndarray]:
    """Total force per link from the stability LP's torque-optimal equilibrium (rows in contact order)."""
    forces = report.stability.forces
    out, row = {}, 0
    for link in links:
        count = 4 if link in FEET else 1
        out[link] = forces[row:row + count].sum(axis=0) if len(forces) >= row + count else np.full(3, np.nan)
        row += count
    return out


def contact_stage_row(robot, result) -> dict:
    report, problem, plan = result.report, result.problem, result.plan
    q = report.q
    data = robot.forward(q)
    base_pos, base_quat = robot.base_from_q(q)
    row = {"contact_stage": plan.stage, "reference_link": plan.reference, "contacts": list(plan.contacts),
           "added": list(plan.added), "surfaces": [plan.surface_names[l] for l in plan.contacts]}
    row.update(dict(zip(BASE_COLUMNS, [*base_pos, *base_quat])))
    row.update(robot.joints_from_q(q))
    targets = problem.targets
    forces = link_forces(report, list(targets))
    for link in LINKS:
        target = targets.get(link)
        reference = result.reference_targets.get(link)
        achieved = data.oMf[robot.contact_links[link].frame_id].translation if target is not None else None
        for group, value in (("target", None if target is None else target.position), ("achieved", achieved),
                             ("reference", None if reference is None else reference.position),
                             ("force", forces.get(link))):
            for k, axis in enumerate(S.AXES):
                row[S.link_column(group, link, axis)] = float(value[k]) if value is not None else np.nan
    residuals = list(result.solution.level_residuals) + [np.nan] * 3
    hint = robot.joint_array(plan.q_hint)
    ref = result.reference_report
    row.update({
        "com_x": float(report.com[0]), "com_y": float(report.com[1]), "com_z": float(report.com[2]),
        "error_support_m": max(report.support_errors.values(), default=0.0),
        "error_new_m": max(report.new_errors.values(), default=0.0),
        "error_posture_rad": float(np.linalg.norm(robot.joint_array(q) - hint)),
        "residual_level1": float(residuals[0]), "residual_level2": float(residuals[1]),
        "residual_level3": float(residuals[2]),
        "stability_margin_n": float(report.stability.margin_n), "com_margin_m": float(report.stability.com_margin_m),
        "torque_ratio": float(report.stability.torque_ratio),
        "reference_margin_n": float(ref.stability.margin_n) if ref is not None else np.nan,
        "reference_com_margin_m": float(ref.stability.com_margin_m) if ref is not None else np.nan,
        "min_self_distance_m": float(report.min_self_distance),
        "min_obstacle_distance_m": float(report.min_obstacle_distance),
        "max_contact_penetration_m": float(report.max_contact_penetration),
        "status": "solved", "iterations": int(result.solution.iterations), "solves": int(result.solves),
        "placement_moves": int(result.placement_moves),
    })
    return row


def postures_table(robot, results) -> pa.Table:
    schema = S.postures_schema(robot.joint_names)
    rows = [contact_stage_row(robot, r) for r in results]
    return pa.Table.from_pylist(rows, schema=schema)


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return np.array([w, x, y, z])


def write_mcap(path, robot, results, obstacle_size, force_scale: float, metadata=None) -> None:
    model = robot.model
    bodies = [f for f in range(model.nframes) if model.frames[f].type == pin.FrameType.BODY]
    depth, width, height = (float(v) for v in obstacle_size)
    with FoxgloveMcapWriter(path, metadata=metadata) as writer:
        for result in results:
            t = float(result.plan.stage)
            data = robot.forward(result.report.q)
            transforms = [frame_transform(t, S.WORLD_FRAME, model.frames[f].name, data.oMf[f].translation,
                                          _wxyz(data.oMf[f].rotation)) for f in bodies]
            writer.write(S.TOPIC_LINKS, "foxglove.FrameTransforms", t, {"transforms": transforms})
            writer.write(S.TOPIC_CONTACTS, "foxglove.SceneUpdate", t,
                         _contacts_scene(t, result, (depth, width, height), force_scale))


def _contacts_scene(t, result, size, force_scale) -> dict:
    depth, width, height = size
    cube = {"pose": pose((0.5 * depth, 0.0, 0.5 * height)), "size": vec3(size), "color": color(0.6, 0.45, 0.3, 0.8)}
    targets = result.problem.targets
    spheres = [{"pose": pose(tg.position), "size": vec3((0.025, 0.025, 0.025)),
                "color": color(0.1, 0.8, 0.2) if link in result.problem.new else color(0.9, 0.1, 0.1)}
               for link, tg in targets.items()]
    arrows = []
    for link, force in link_forces(result.report, list(targets)).items():
        magnitude = float(np.linalg.norm(force))
        if not np.isfinite(magnitude) or magnitude < 1e-9:
            continue
        direction = force / magnitude
        arrows.append({"pose": pose(targets[link].position, _arrow_quat(direction)),
                       "shaft_length": magnitude * force_scale, "shaft_diameter": 0.008,
                       "head_length": 0.02, "head_diameter": 0.02, "color": color(0.2, 0.4, 1.0)})
    texts = [{"pose": pose(np.asarray(tg.position) + np.array([0, 0, 0.04])), "billboard": True, "font_size": 12.0,
              "scale_invariant": True, "color": color(1, 1, 1), "text": f"C{result.plan.stage} {link}"}
             for link, tg in targets.items()]
    entity = {"timestamp": stamp(t), "frame_id": S.WORLD_FRAME, "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": False}
    return {"deletions": [], "entities": [
        {**entity, "id": "robot_obstacle", "cubes": [cube]},
        {**entity, "id": "contacts", "spheres": spheres, "arrows": arrows, "texts": texts}]}


def _arrow_quat(direction: np.ndarray) -> np.ndarray:
    """Rotation taking Foxglove's arrow axis (+x) onto `direction` (w, x, y, z)."""
    rotation = pin.Quaternion.FromTwoVectors(np.array([1.0, 0.0, 0.0]), np.asarray(direction, float))
    return np.array([rotation.w, rotation.x, rotation.y, rotation.z])


def contact_plan_table(plan) -> pa.Table:
    """contact_plan.parquet: the robot's contact stages and their provenance (schemas/postures.py)."""
    rows = [{"contact_stage": k, "contacts": list(s.contacts), "surfaces": [s.surface(l) for l in s.contacts],
             "modes": [s.mode(l) for l in s.contacts], "origin": s.origin, "sources": list(s.sources),
             "hint_stage": s.hint_stage, "reason": s.reason} for k, s in enumerate(plan)]
    return pa.Table.from_pylist(rows, schema=S.CONTACT_PLAN_SCHEMA)


def change_text(before, after, names=SHORT, start: str = "(start)") -> str:
    """The transition between two contact sets as "+LK -LF" (placements first, LINKS order)."""
    parts = [f"+{names.get(l, l)}" for l in LINKS if l in after and l not in before]
    parts += [f"-{names.get(l, l)}" for l in LINKS if l in before and l not in after]
    return " ".join(parts) or start


def format_contact_plan(plan: pd.DataFrame, demonstrated: list[list[str]]) -> str:
    """contact_plan.parquet as text: the robot's stages beside the demonstrated stages they stand for."""
    header = ["robot", "change", "contacts", "origin", "demonstrated", "reason"]
    rows, previous = [], None
    for _, row in plan.sort_values("contact_stage").iterrows():
        contacts = list(row["contacts"])
        sources = [int(k) for k in row["sources"]]
        shown = "; ".join(f"C{k} {change_text(demonstrated[k - 1] if k else demonstrated[0], demonstrated[k])}"
                          for k in sources if 0 <= k < len(demonstrated)) or "-"
        rows.append([f"C{int(row['contact_stage'])}",
                     change_text(previous if previous is not None else contacts, contacts),
                     " ".join(SHORT[l] for l in contacts), row["origin"], shown, row["reason"] or ""])
        previous = contacts
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header) - 1)] + [0]
    return "\n".join("  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in [header] + rows)
