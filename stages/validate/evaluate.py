"""Judge a simulation log against its plan: every criterion of validation.json and the verdict.

The thresholds come from the `validate:` config section (config/defaults.yaml);
the criteria themselves are the pure functions of stages/validate/criteria.py.
"""

from __future__ import annotations

import numpy as np

from mcplan.errors import ConfigError
from schemas import LINKS
from schemas.transitions import SURFACES
from schemas.validate import CRITERIA
from stages.validate import criteria as C
from stages.validate.plan_input import Plan
from stages.validate.simulate import SimLog


def planned_frames(robot, plan: Plan, plan_times: np.ndarray) -> np.ndarray:
    """(N, L, 3) planned contact-frame positions by forward kinematics of the planned postures."""
    base_pos, base_quat = plan.base_at(plan_times)
    q = np.tile(robot.q_from_joints(), (len(plan_times), 1))
    q[:, :3] = base_pos
    q[:, 3:7] = base_quat[:, [1, 2, 3, 0]]  # x, y, z, w (base_at normalises)
    q[:, [robot.q_index[name] for name in plan.joint_names]] = plan.joints_at(plan_times)
    frame_ids = [robot.frame_id(robot.contact_links[link].frame) for link in LINKS]
    data = robot.create_data()
    out = np.zeros((len(plan_times), len(LINKS), 3))
    for i, qi in enumerate(q):
        robot.forward(qi, data)
        out[i] = [data.oMf[f].translation for f in frame_ids]
    return out


def _per_link(values: np.ndarray) -> dict:
    return {link: round(float(v), 5) for link, v in zip(LINKS, values)}


def _trunk_indices(shape_names: list[str], trunk: list[str]) -> list[int]:
    unknown = sorted(set(trunk) - set(shape_names))
    if unknown:
        raise ConfigError(f"validate.trunk_shapes: COMAN has no shapes {unknown}")
    return [shape_names.index(s) for s in trunk]


def _contact_stage_details(plan: Plan, log: SimLog, link_shapes: dict[int, int], params: dict) -> list[dict]:
    details = []
    for stage in sorted({c.contact_stage for c in plan.contacts}):
        mid = plan.mid_hold_time(stage) - plan.time_s[0]
        mask = C.window_mask(log.time_s, mid, float(params["fidelity_window_s"]))
        planned = [{"link": LINKS.index(c.link), "surface": SURFACES.index(c.surface), "point": c.point}
                   for c in plan.contacts_of(stage)]
        result = C.stage_fidelity(log.shape_force, log.frame_pos, mask, planned, link_shapes)
        contacts = []
        for entry in result["contacts"]:
            ok = (entry["force_n"] >= params["contact_force_min_n"]
                  and entry["distance_m"] <= params["contact_position_tolerance_m"])
            contacts.append({"link": LINKS[entry["link"]], "surface": SURFACES[entry["surface"]],
                             "force_n": round(entry["force_n"], 3), "distance_m": round(entry["distance_m"], 5),
                             "touching_surface": (SURFACES[entry["touching_surface"]]
                                                  if entry["touching_surface"] >= 0 else None),
                             "passed": bool(ok)})
        unplanned = {log.shape_names[s]: round(f, 3) for s, f in sorted(result["unplanned"].items())}
        details.append({"contact_stage": int(stage), "time_s": round(float(mid), 4), "contacts": contacts,
                        "unplanned": unplanned,
                        "passed": bool(all(c["passed"] for c in contacts)
                                       and all(f <= params["unplanned_force_max_n"] for f in unplanned.values()))})
    return details


def _final_floor_shapes(plan: Plan, link_shapes: dict[int, int]) -> set[int]:
    """Shapes allowed on the floor in the final hold: the final stage's planned floor contacts."""
    final_contact_stage = int(plan.contact_stage[-1])
    planned = plan.contacts_of(final_contact_stage)
    if planned:
        return {link_shapes[LINKS.index(c.link)] for c in planned if c.surface == "floor"}
    return {link_shapes[i] for i in np.flatnonzero(plan.active[-1])}


def _no_fall(log: SimLog, base_error: np.ndarray, base_angle: np.ndarray, params: dict) -> dict:
    trunk = C.trunk_force(log.shape_force, _trunk_indices(log.shape_names, params["trunk_shapes"]))
    return {
        "no_fall_base_position": C.criterion(base_error.max(), params["base_position_tolerance_m"], "<=", "m",
                                             {"time_s": round(float(log.time_s[np.argmax(base_error)]), 4)}),
        "no_fall_base_angle": C.criterion(base_angle.max(), params["base_angle_tolerance_deg"], "<=", "deg",
                                          {"time_s": round(float(log.time_s[np.argmax(base_angle)]), 4)}),
        "no_fall_trunk_contact": C.criterion(trunk.max(), params["trunk_contact_force_n"], "<=", "N"),
    }


def _fidelity(contact_stages: list[dict], log: SimLog, params: dict) -> dict:
    """The weakest and the farthest planned contact over all mid-holds, and the strongest unplanned one:
    with the scene over all mid-holds, or between robot shapes (a self-contact) over the whole run."""
    planned = [{**c, "contact_stage": s["contact_stage"]} for s in contact_stages for c in s["contacts"]]
    weakest = min(planned, key=lambda c: c["force_n"], default=None)
    farthest = max(planned, key=lambda c: c["distance_m"], default=None)
    unplanned = max(((f, s["contact_stage"], shape) for s in contact_stages for shape, f in s["unplanned"].items()),
                    default=(0.0, None, None))
    unplanned_detail = None if unplanned[1] is None else {"contact_stage": unplanned[1], "shape": unplanned[2]}
    self_force, sample, shapes = C.strongest_self_contact(log.self_force)
    if self_force > unplanned[0]:
        unplanned = (self_force,)
        unplanned_detail = {"self_contact": [log.shape_names[s] for s in shapes],
                            "time_s": round(float(log.time_s[sample]), 4)}

    def where(contact):
        return None if contact is None else {k: contact[k] for k in ("contact_stage", "link", "surface")}

    return {
        "contact_fidelity_force": C.criterion(None if weakest is None else weakest["force_n"],
                                              params["contact_force_min_n"], ">=", "N", where(weakest)),
        "contact_fidelity_position": C.criterion(None if farthest is None else farthest["distance_m"],
                                                 params["contact_position_tolerance_m"], "<=", "m",
                                                 where(farthest)),
        "unplanned_contact": C.criterion(unplanned[0], params["unplanned_force_max_n"], "<=", "N",
                                         unplanned_detail),
    }


def _final_state(plan: Plan, log: SimLog, link_shapes: dict[int, int], params: dict) -> dict:
    floor = C.final_floor_force(log.shape_force, log.final_hold, _final_floor_shapes(plan, link_shapes))
    return {
        "final_floor_contact": C.criterion(floor, params["final_floor_force_max_n"], "<=", "N"),
        "final_base_drift": C.criterion(C.base_drift(log.base_pos, log.final_hold), params["final_base_drift_m"],
                                        "<=", "m"),
    }


def _execution(plan: Plan, log: SimLog, robot, link_shapes: dict[int, int], plan_times: np.ndarray,
               plan_frames: np.ndarray, params: dict) -> dict:
    """Penetration, slip, tracking and servo saturation over the whole run."""
    shapes = [link_shapes[i] for i in range(len(LINKS))]
    link_force = log.shape_force[:, shapes, :]
    log_dt = float(log.time_s[1] - log.time_s[0]) if len(log.time_s) > 1 else 1.0
    planned, touch_n = plan.active_at(plan_times), float(params["contact_force_min_n"])
    regrasp_gap = int(round(float(params["slip_regrasp_gap_s"]) / log_dt))
    slip_args = (link_force, planned, touch_n, regrasp_gap)
    velocity = log.slide_velocity[:, shapes]
    slide = C.integrated(velocity, log_dt)
    slip, phase = C.support_slip(slide, *slip_args)
    # reported only: the slide accumulated over each link's whole hold, and the travel of its contact
    # frame (rolling and pivoting included)
    hold_slide, _ = C.support_slip(slide, *slip_args, whole_hold=True)
    frame_travel, _ = C.support_slip(log.frame_pos, *slip_args)
    limited = C.at_friction_limit(log.friction_force[:, shapes], link_force.sum(axis=2), touch_n,
                                  log.friction_coefficient, float(params["friction_limit_ratio"]))
    at_friction_limit = C.friction_limit_time(limited, planned, log_dt)
    sliding, creeping = C.slip_split(velocity, limited, link_force, touch_n, phase, log_dt, regrasp_gap)
    contact_stage_of = plan.contact_stage_at(plan_times)
    phase_of = np.where(log.final_hold, "final_hold", plan.phase_at(plan_times))
    slides = C.largest_slides(slide, link_force, planned, touch_n, C.runs_of(contact_stage_of, phase_of),
                              int(params["slip_report_count"]), regrasp_gap)
    worst = int(np.argmax(slip))
    start, end = phase[worst] or (0, 1)
    track_mean, track_per_link = C.tracking_error(log.frame_pos, plan_frames)
    saturation = C.saturation_fraction(log.torque, robot.effort_limit, float(params["saturation_ratio"]))
    return {
        "max_penetration": C.criterion(log.penetration.max(), params["max_penetration_m"], "<=", "m"),
        "support_slip": C.criterion(slip.max(), params["support_slip_m"], "<=", "m", {
            "link": LINKS[worst],
            "phase_s": [round(float(log.time_s[start]), 3), round(float(log.time_s[end - 1]), 3)],
            "per_link_m": _per_link(slip), "hold_slide_m": _per_link(hold_slide),
            "frame_travel_m": _per_link(frame_travel), "friction_limit_s": _per_link(at_friction_limit),
            "at_friction_limit_m": _per_link(sliding), "below_friction_limit_m": _per_link(creeping),
            "largest_slides": [{"link": LINKS[link], "contact_stage": int(contact_stage_of[a]),
                                "phase": str(phase_of[a]),
                                "time_s": [round(float(log.time_s[a]), 3), round(float(log.time_s[b - 1]), 3)],
                                "slide_m": round(distance, 5)} for distance, a, b, link in slides]}),
        "tracking_error": C.criterion(track_mean, params["tracking_error_mean_m"], "<=", "m",
                                      _per_link(track_per_link)),
        "servo_saturation": C.criterion(saturation.max(), params["saturation_fraction_max"], "<=", "fraction",
                                        {"joint": robot.joint_names[int(np.argmax(saturation))]}),
    }


def evaluate(plan: Plan, log: SimLog, robot, params: dict) -> tuple[dict, dict]:
    """(validation.json content, per-sample series for sim.parquet)."""
    plan_times = np.minimum(plan.time_s[0] + log.time_s, plan.time_s[-1])  # the final hold keeps the last pose
    plan_pos, plan_quat = plan.base_at(plan_times)
    base_error, base_angle = C.base_deviation(log.base_pos, log.base_quat, plan_pos, plan_quat)
    link_shapes = dict(enumerate(log.link_shapes(robot)))
    plan_frames = planned_frames(robot, plan, plan_times)
    contact_stages = _contact_stage_details(plan, log, link_shapes, params)
    results = {**_no_fall(log, base_error, base_angle, params), **_fidelity(contact_stages, log, params),
               **_final_state(plan, log, link_shapes, params),
               **_execution(plan, log, robot, link_shapes, plan_times, plan_frames, params)}
    assert tuple(results) == CRITERIA
    outcome, failed = C.verdict(results)
    validation = {"verdict": outcome, "failed": failed, "criteria": results, "contact_stages": contact_stages,
                  "settle": log.settle, "duration_s": round(float(log.time_s[-1]), 4),
                  "samples": int(len(log.time_s))}
    series = {"contact_stage": plan.contact_stage_at(plan_times), "base_error_m": base_error,
              "base_angle_deg": base_angle,
              "track": np.linalg.norm(log.frame_pos - plan_frames, axis=-1),
              "torque_ratio": (np.abs(log.torque) / robot.effort_limit[None, :]).max(axis=1)}
    return validation, series
