"""Contact placement: move each new contact's target on its surface to maximise the stability margin.

Region.  A new contact's target stays on its surface, within
`placement_region_m` of its reference and `placement_edge_margin_m` inside
the face's edges (`placement_knee_edge_margin_m` for knees: a knee may land
near the near edge with the shin over the near face).  The reference is the
scaled demonstrated contact point, clamped into those margins.

Rigid links.  When the new contact's frame is on the same rigid body as a
held support (an elbow placed after its hand: both on the forearm), the two
contact points keep their distance D on the body, so on a common plane the
new target must lie on the circle of radius D around the support's target.
The reference is then the circle point nearest the scaled reference, and the
search moves along the circle (by arc length) instead of freely in (u, v).

Search (a compass pattern search, deterministic):

    x = reference (u, v), or the angle on the circle; step s = placement_step_m
    solve the stage at x (the "reference" posture and margin)
    repeat placement_rounds times:
        for each new contact, for each of its directions (+-u, +-v, or +-arc):
            x' = x moved by s; skip it when outside the region
            solve the stage at x' from the best posture so far (warm start, at most
            placement_max_iterations when the best is feasible)
            accept x' when the posture passes every check (PostureJudge) and its
            margin exceeds the best by more than placement_min_gain_n
        no move accepted in a round: s <- s / 2 (stop below placement_min_step_m)

Feet are not searched: a new sole is placed flat, facing +x, at its
reference (the sample's feet are all placed at C0, see sequence.py).

A move is only ever accepted when it is feasible and improves the margin, so
the placed margin is never below the reference's.  When the reference itself
cannot be solved, a move is accepted when it is feasible, fails a later
check of the judge, or misses the same binding check by less (a knee too
far from the edge walks towards it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.postures.formulation import ContactStageProblem, Target
from stages.postures.geometry import FEET, Surface


@dataclass
class Region:
    link: str
    surface: Surface
    reference_uv: np.ndarray     # the region's centre: the (clamped or projected) reference
    scaled_uv: np.ndarray        # the scaled demonstrated reference before clamping
    radius: float
    margins: tuple               # edge margins (u_low, u_high, v_low, v_high)
    circle_centre: np.ndarray | None = None   # rigid-link case: the held support's (u, v)
    circle_radius: float = 0.0

    def target_uv(self, x) -> np.ndarray:
        if self.circle_centre is None:
            return np.asarray(x, float)
        angle = float(np.atleast_1d(x)[0])
        return self.circle_centre + self.circle_radius * np.array([np.cos(angle), np.sin(angle)])

    def admissible(self, x) -> bool:
        uv = self.target_uv(x)
        return bool(np.linalg.norm(uv - self.reference_uv) <= self.radius + 1e-9 and self.within_edges(uv))

    def within_edges(self, uv) -> bool:
        return bool(np.linalg.norm(self.surface.clamp(uv, self.margins) - uv) < 1e-9)

    def start(self):
        if self.circle_centre is None:
            return self.reference_uv.copy()
        d = self.reference_uv - self.circle_centre
        return np.array([np.arctan2(d[1], d[0])])

    def moves(self, x, step: float) -> list:
        if self.circle_centre is None:
            return [x + step * np.array(d, float) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        dtheta = step / max(self.circle_radius, 1e-9)
        return [x + dtheta, x - dtheta]

    def target(self, x) -> Target:
        return Target(self.link, self.surface, self.surface.point(self.target_uv(x)))


def edge_margins(params: dict, link: str) -> tuple:
    margin = float(params["placement_knee_edge_margin_m"] if link.endswith("Knee")
                   else params["placement_edge_margin_m"])
    return (margin, margin, margin, margin)


def rigid_partner(robot, link: str, supports: dict[str, Target], surface: Surface):
    """A held support on the same body as `link` and on the same plane, with the distance of their points."""
    model = robot.model
    joint = model.frames[robot.contact_links[link].frame_id].parentJoint
    for other, target in supports.items():
        other_frame = robot.contact_links[other].frame_id
        if model.frames[other_frame].parentJoint != joint or target.surface.name != surface.name:
            continue
        here = model.frames[robot.contact_links[link].frame_id].placement.translation
        there = model.frames[other_frame].placement.translation
        return target, float(np.linalg.norm(here - there))
    return None, 0.0


def make_region(robot, params: dict, link: str, surface: Surface, reference: np.ndarray,
                supports: dict[str, Target]) -> Region:
    margins = edge_margins(params, link)
    scaled = surface.coordinates(reference)
    radius = float(params["placement_region_m"])
    partner, distance = rigid_partner(robot, link, supports, surface)
    if partner is None:
        return Region(link, surface, surface.clamp(scaled, margins), scaled, radius, margins)
    centre = surface.coordinates(partner.position)
    direction = scaled - centre
    norm = np.linalg.norm(direction)
    direction = direction / norm if norm > 1e-9 else np.array([-1.0, 0.0])
    region = Region(link, surface, centre + distance * direction, scaled, radius, margins, centre, distance)
    if not region.admissible(region.start()):  # the nearest circle point is too close to an edge
        angles = region.start()[0] + np.linspace(-np.pi, np.pi, 721)
        inside = [a for a in angles if region.within_edges(region.target_uv(a))]
        if inside:
            best = min(inside, key=lambda a: np.linalg.norm(region.target_uv(a) - scaled))
            region.reference_uv = region.target_uv(best)
    return region


CHECK_ORDER = ("joint_limit", "support", "reach", "self_collision", "collision", "stability", "torque")


def _score(report) -> tuple:
    """Feasible postures by their margin (N); infeasible ones by how far down the judge's checks they get
    (a posture failing only on stability passed every geometric check: the excesses of different checks
    are in different units), then by how little they miss their binding check."""
    if report.ok:
        return (1, 0, report.stability.margin_n)
    rank = CHECK_ORDER.index(report.binding) if report.binding in CHECK_ORDER else 0
    return (0, rank, -report.excess)


@dataclass
class PlacementResult:
    problem: ContactStageProblem
    solution: object
    report: object
    reference_report: object | None
    reference_targets: dict[str, Target]
    solves: int
    moves: int


def place_contacts(params: dict, problem: ContactStageProblem, regions: dict[str, Region], q_start: np.ndarray,
                   solve, rounds: int | None = None) -> PlacementResult:
    """Pattern search over the new contacts' targets.

    `solve(problem, q, approach, short)` -> (solution, report, solves); `short`: a capped warm-started trial.
    """
    xs = {link: region.start() for link, region in regions.items()}

    def problem_at(points) -> ContactStageProblem:
        new = dict(problem.new)
        new.update({link: regions[link].target(x) for link, x in points.items()})
        return problem.with_new(new)

    reference_problem = problem_at(xs)
    solution, report, solves = solve(reference_problem, q_start, True)
    reference_report = report if report.ok else None
    best = (dict(xs), solution, report, _score(report))
    step, moves = float(params["placement_step_m"]), 0
    min_gain = float(params["placement_min_gain_n"])
    placeable = [link for link in regions if link not in FEET]
    for _ in range(int(params["placement_rounds"]) if rounds is None else rounds):
        if not placeable:
            break
        improved = False
        for link in placeable:
            for x in regions[link].moves(best[0][link], step):
                if not regions[link].admissible(x):
                    continue
                trial = dict(best[0])
                trial[link] = x
                # trials around a feasible incumbent are short; walking an infeasible one gets full solves
                sol, rep, n = solve(problem_at(trial), best[1].q, False, best[2].ok)
                solves += n
                score = _score(rep)
                gain = min_gain if best[2].ok else 1e-4
                if score[:2] > best[3][:2] or (score[:2] == best[3][:2] and score[2] > best[3][2] + gain):
                    best, improved, moves = (trial, sol, rep, score), True, moves + 1
                    break
        if not improved:
            step *= 0.5
            if step < float(params["placement_min_step_m"]):
                break
    return PlacementResult(problem_at(best[0]), best[1], best[2], reference_report,
                           reference_problem.new, solves, moves)
