"""Every output sample checked: collisions, support drift, joint limits, quasi-static feasibility.

Per sample (FCL distances through the IK library's collision model, the
stability measure of stages/stability):

- clearance_m: the smallest distance of every shape except the active contacts'
  touching shapes (and, while placed or lifted off, the moving link's) to obstacle and floor; it must be >= 0, and during "move" the
  moving limb (the shapes of the moving link's chain and of what hangs below
  it, touching shapes of active contacts excepted) must stay >= clearance_m;
- an active contact's touching shape may sink at most contact_penetration_m into
  its own surface and keeps >= 0 from the other obstacle;
- self-collision: every checked pair (all of Robot.self_collision_pairs: every
  shape pair more than three joints apart) >= the self-collision safety
  distance δs less self_distance_tolerance_m (0.1 mm: the first-order dampers
  hold a pair sliding along δs to within micrometres, and a timing-spline sample
  between two IK nodes may dip 10 µm under it, three orders of magnitude below
  what validate could feel); the closest pair of each sample is kept for the summary;
- support drift: an active contact frame stays within support_drift_m of where
  it was when the contact was made (its first active sample);
- joint limits;
- stability_margin_n > min_margin_n on the active contacts and torque_ratio <= 1.

`check` raises a StageError naming the transition, the phase, the sample and the value.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from mcplan.errors import StageError
from models.layout import joint_q_slice
from stages.ik import CollisionModel
from stages.transitions.geometry import surface_body

NUMERICAL_ZERO_M = 1e-6  # m: a distance of -1e-10 from a shape resting on a surface is contact, not penetration


@dataclass
class Metrics:
    clearance_m: np.ndarray          # every non-contact shape to obstacle/floor
    limb_clearance_m: np.ndarray     # moving limb to obstacle/floor (inf outside "move")
    contact_gap_m: np.ndarray        # touching shapes to their own surface (most negative = deepest)
    contact_other_m: np.ndarray      # touching shapes to the other obstacle
    self_distance_m: np.ndarray      # the closest checked self-collision pair
    self_pair: np.ndarray            # its name, "A-B" (object array)
    drift_m: np.ndarray
    limit_excess_rad: np.ndarray
    stability_margin_n: np.ndarray
    torque_ratio: np.ndarray


def touching_sets(contacts, phases, moving, surfaces_of_moving) -> list[dict]:
    """Per sample the links whose touching shape may touch its surface: the active contacts, and during
    "place" the link being placed (it reaches its surface at the end of the phase)."""
    out = []
    for k, active in enumerate(contacts):
        allowed = dict(active)
        if phases[k] in ("place", "lift") and moving[k] and surfaces_of_moving[k]:
            allowed.update(zip(moving[k].split(","), surfaces_of_moving[k].split(",")))
        out.append(allowed)
    return out


def measure(world, evaluator, q: np.ndarray, contacts: list[dict], phases: list[str], moving: list[str],
            surfaces_of_moving: list[str]) -> Metrics:
    robot, model = world.robot, world.robot.model
    joint_q = joint_q_slice(model)
    data = model.createData()
    names = [o.name for o in world.obstacles]
    collision = CollisionModel(world.shapes, world.obstacles, robot.self_collision_pairs,
                               [(s.name, o) for s in world.shapes for o in names])
    obstacle_plan = collision.plan(collision.obstacle_pairs)
    self_plan = collision.plan(collision.self_pairs)
    shape_index = {s.name: i for i, s in enumerate(world.shapes)}
    n = len(q)
    out = {k: np.full(n, np.inf) for k in ("clearance_m", "limb_clearance_m", "contact_gap_m", "contact_other_m")}
    out.update(self_distance_m=np.zeros(n), self_pair=np.full(n, "", dtype=object), drift_m=np.zeros(n), limit_excess_rad=np.zeros(n),
               stability_margin_n=np.zeros(n), torque_ratio=np.zeros(n))
    anchors: dict[str, np.ndarray] = {}
    last_key, result = None, None
    touching = touching_sets(contacts, phases, moving, surfaces_of_moving)
    kin = SimpleNamespace(data=data)
    for k in range(n):
        pin.framesForwardKinematics(model, data, q[k])
        collision.place(kin)
        d = obstacle_plan.evaluate()
        flat = np.full(len(obstacle_plan.names), np.inf)
        np.minimum.at(flat, d.index, d.distance)  # a pair may come as several rows (e.g. a box's corners)
        distance = flat.reshape(len(world.shapes), len(names))  # pairs are listed shape by shape
        free = np.ones(len(world.shapes), bool)
        for link, surface in touching[k].items():
            i = shape_index[world.touching_shape(link)]
            own = names.index(surface_body(surface))
            free[i] = False
            out["contact_gap_m"][k] = min(out["contact_gap_m"][k], distance[i, own])
            out["contact_other_m"][k] = min(out["contact_other_m"][k], distance[i, 1 - own])
        out["clearance_m"][k] = distance[free].min()
        if phases[k] == "move" and moving[k]:
            limb = [shape_index[s] for s in world.limb_shapes(moving[k])]
            limb = [i for i in limb if free[i]]
            if limb:
                out["limb_clearance_m"][k] = distance[limb].min()
        selfd = self_plan.evaluate()
        closest = int(np.argmin(selfd.distance))
        out["self_distance_m"][k] = selfd.distance[closest]
        out["self_pair"][k] = "-".join(selfd.pairs[closest])
        # support drift from where each contact was made
        for link in list(anchors):
            if link not in contacts[k]:
                del anchors[link]
        worst = 0.0
        for link in contacts[k]:
            position = data.oMf[robot.contact_links[link].frame_id].translation
            anchor = anchors.setdefault(link, position.copy())
            worst = max(worst, float(np.linalg.norm(position - anchor)))
        out["drift_m"][k] = worst
        joints = q[k][joint_q]
        out["limit_excess_rad"][k] = max(0.0, float(np.max(model.lowerPositionLimit[joint_q] - joints)),
                                         float(np.max(joints - model.upperPositionLimit[joint_q])))
        key = (q[k].tobytes(), tuple(contacts[k].items()))
        if key != last_key:  # a held posture is evaluated once
            result = evaluator.evaluate(q[k], world.stability_contacts(data, contacts[k]))
            last_key = key
        out["stability_margin_n"][k] = result.margin_n
        out["torque_ratio"][k] = result.torque_ratio
    return Metrics(**out)


def closest_self_pair(metrics: Metrics, time_s: np.ndarray) -> dict:
    """The closest approach of any checked self-collision pair over the samples: distance, pair, time."""
    sample = int(np.argmin(metrics.self_distance_m))
    return {"distance_m": round(float(metrics.self_distance_m[sample]), 5), "pair": str(metrics.self_pair[sample]),
            "time_s": round(float(time_s[sample]), 3)}


def first_failure(metrics: Metrics, params: dict, self_safety: float) -> tuple[int, str] | None:
    """(sample, description) of the first violated check, or None."""
    tests = [
        (metrics.clearance_m < -NUMERICAL_ZERO_M, "a shape penetrates obstacle or floor", metrics.clearance_m, "m"),
        (metrics.limb_clearance_m < float(params["clearance_m"]), "the moving limb is closer than "
         f"{params['clearance_m']} m to obstacle or floor", metrics.limb_clearance_m, "m"),
        (metrics.contact_gap_m < -float(params["contact_penetration_m"]), "a contact sinks too deep into its "
         "surface", metrics.contact_gap_m, "m"),
        (metrics.contact_other_m < -NUMERICAL_ZERO_M, "a contact shape penetrates the other obstacle",
         metrics.contact_other_m,
         "m"),
        (metrics.self_distance_m < self_safety - float(params["self_distance_tolerance_m"]),
         f"self-collision distance below {self_safety} m",
         metrics.self_distance_m, "m", metrics.self_pair),
        (metrics.drift_m > float(params["support_drift_m"]), "a support contact drifts", metrics.drift_m, "m"),
        (metrics.limit_excess_rad > 1e-9, "a joint leaves its limits", metrics.limit_excess_rad, "rad"),
        (~(metrics.stability_margin_n > float(params["min_margin_n"])), "not statically stable on the active "
         f"contacts (margin <= {params['min_margin_n']} N)", metrics.stability_margin_n, "N"),
        (~(metrics.torque_ratio <= 1.0 + 1e-6), "static torques beyond the effort limits", metrics.torque_ratio,
         "x limit"),
    ]
    found = [(int(np.argmax(bad)), text, values, where[0] if where else None)
             for bad, text, values, _, *where in tests if bad.any()]
    if not found:
        return None
    sample, text, values, where = min(found, key=lambda f: f[0])
    return sample, f"{text} ({values[sample]:.4g}{'' if where is None else ', ' + where[sample]})"


def check(metrics: Metrics, params: dict, self_safety: float, transitions: list[str], phases: list[str],
          time_s: np.ndarray) -> None:
    failure = first_failure(metrics, params, self_safety)
    if failure is not None:
        sample, text = failure
        raise StageError(f"transition {transitions[sample] or 'start'}, phase {phases[sample]}, "
                         f"t = {time_s[sample]:.2f} s: {text}", stage="transitions")
