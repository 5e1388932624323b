"""The search for the robot's contact plan: best-first over edits of the demonstrated sequence.

A candidate plan (contact_plan.RobotStage tuple) is judged by the postures
stage's own sequence solver (sequence.solve_sequence: stage postures solved in
order, supports held, placement, the weight shifted before every release, the
C0 feet looked ahead).  It is accepted when every stage solves and every stage's
stability margin is at least `contact_plan.min_margin_n`; one contact changes
per transition by construction (contact_plan.split_changes), and the stage a
release leaves behind is itself a solved stage, so every transition's support
set holds the robot.

A rejected candidate names its first failing stage f and the binding check.
Its repairs are the edit operators that act there: the release at f (or the
one f's weight shift prepares, or the last one before f) made after the next
placement, or after the one after; stage f or that release stage dropped (a
transient stage, shorter than `transient_stage_s`, costs less to drop); a
forearm put down beside a hand that is down at f; a knee down at f placed
on the near top edge instead (from the stage that placed it).  Candidates are tried in
order of their cost (the sum of their edits' costs, `contact_plan.costs`) less
`progress_weight` x the fraction of its stages their parent held: a repair of
a plan that failed near its goal comes before one of a plan that failed early
(a knee put on the edge for a release at C4 that then misses C8 is repaired
at C8 before the other C4 repairs are tried); the first accepted one is the plan.  Its score, reported, is
`margin_weight_per_n` x its minimum margin minus its cost.  The stages of a
candidate that start like an evaluated one are not solved again
(solve_all's prefix cache), and an edited candidate's C0 feet look ahead
from where its parent's got furthest (the edit is after that point, so
those stages come from the cache).  When `max_candidates` candidates are rejected
the stage fails naming the best candidate's binding stage and check.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from mcplan.errors import StageError
from mcplan.progress import Progress
from stages.contacts.priorities import load_chain_table, transition
from schemas.postures import KNEE_ON_EDGE
from stages.postures.contact_plan import (FOREARM_OF, Edit, RobotStage, add_support, change, drop_stage,
                                          keep_support, make_before_break, releases, set_mode, split_changes,
                                          transient_stages)
from stages.postures.sequence import ContactStagePlan, SequenceFailure, kept_supports, solve_sequence


@dataclass(frozen=True, order=True)
class Candidate:
    priority: float          # cost - progress_weight x the fraction of stages its parent held
    order: int
    cost: float = field(compare=False)
    plan: tuple[RobotStage, ...] = field(compare=False)
    edits: tuple[Edit, ...] = field(compare=False)
    first_advance: float = field(default=0.0, compare=False)   # where its parent got furthest


@dataclass
class Rejection:
    """Why a candidate failed: its first failing robot stage and the binding check."""

    stage: int
    binding: str
    excess: float
    detail: str
    releasing: bool        # the failure is the weight shift before the next stage's release
    foot_advance: float = 0.0   # the C0 feet's look-ahead of the attempt that got furthest

    def reason(self) -> str:
        return f"C{self.stage} {self.binding} short by {self.excess:.3g} {self.detail}".strip()


@dataclass
class PlanResult:
    plan: tuple[RobotStage, ...]
    edits: tuple[Edit, ...]
    results: list
    foot_advance: float
    attempts: list
    candidates: int                    # candidates evaluated
    score: float
    cost: float
    log: list = field(default_factory=list)   # per evaluated candidate: (edit lines, outcome)


class ContactPlanner:
    """Builds the postures stage's stage plans of a robot plan and searches for one that holds."""

    def __init__(self, scene, refs: dict[int, dict[str, np.ndarray]], hints: dict[int, np.ndarray],
                 params: dict, reference_order):
        self.scene, self.refs, self.hints = scene, refs, hints
        self.params = params
        self.table = load_chain_table()
        self.reference_order = list(reference_order)
        self.cache: dict = {}

    # --- a robot plan as the sequence solver's input -------------------------------------------------
    def reference(self, stage: RobotStage, link: str) -> tuple[int | str, np.ndarray]:
        """(where it comes from, point) of `link`'s contact reference in robot stage `stage`: the
        demonstrated stage it stands for, else the nearest demonstrated stage with that contact (the
        later on a tie), else (a support the demonstration never used) derived from its partner."""
        source, point = self._demonstrated_reference(stage, link)
        if stage.mode(link) == KNEE_ON_EDGE:
            # on the near top edge (x = 0 is the near face), as far in as a knee may land from it
            point = np.array([float(self.scene.params["placement_knee_edge_margin_m"]), point[1], point[2]])
            source = f"{source} on edge"
        return source, point

    def _demonstrated_reference(self, stage: RobotStage, link: str) -> tuple[int | str, np.ndarray]:
        preferred = [stage.hint_stage, *reversed(stage.sources)]
        for k in preferred:
            if link in self.refs.get(k, {}):
                return k, self.refs[k][link]
        having = sorted((abs(k - stage.hint_stage), -k) for k, points in self.refs.items() if link in points)
        if having:
            k = -having[0][1]
            return k, self.refs[k][link]
        hand = next((h for h, elbow in FOREARM_OF.items() if elbow == link), None)
        if hand is not None and hand in stage.contacts:
            k, point = self._demonstrated_reference(stage, hand)
            return f"{hand}@{k}", point + self.forearm_offset(hand)
        raise StageError(f"no contact reference for {link} in any demonstrated stage", stage="postures")

    def forearm_offset(self, hand: str) -> np.ndarray:
        """Where a forearm put down beside its hand lies: the model's hand-to-elbow distance back
        towards the body (-x, away from the obstacle's far side)."""
        robot = self.scene.robot
        data = robot.forward(robot.home_q())
        elbow = FOREARM_OF[hand]
        length = float(np.linalg.norm(robot.frame_position(data, robot.contact_links[hand].frame)
                                      - robot.frame_position(data, robot.contact_links[elbow].frame)))
        return np.array([-length, 0.0, 0.0])

    def stage_plans(self, plan: tuple[RobotStage, ...]) -> list[ContactStagePlan]:
        out = []
        for k, stage in enumerate(plan):
            previous = plan[k - 1].contacts if k else stage.contacts
            rule = transition(previous, stage.contacts, self.table, self.reference_order)
            refs, sources = {}, []
            for link in stage.contacts:
                source, point = self.reference(stage, link)
                refs[link] = np.asarray(point, float)
                sources.append((link, source))
            key = (k, stage.contacts, stage.surfaces, stage.modes, stage.hint_stage, tuple(sources))
            out.append(ContactStagePlan(
                stage=k, contacts=list(rule.contacts), support=list(rule.support), added=list(rule.added),
                reference=rule.reference_link, weights=dict(zip(rule.contacts, rule.weights)),
                surface_names=dict(stage.surfaces), refs=refs, q_hint=self.hints[stage.hint_stage], key=key))
        return out

    # --- judging one candidate ---------------------------------------------------------------------
    def evaluate(self, plan: tuple[RobotStage, ...], first_advance: float = 0.0, progress=None):
        """(results, foot_advance, attempts) when the plan holds, else a Rejection."""
        plans = self.stage_plans(plan)
        try:
            results, advance, attempts = solve_sequence(self.scene, plans, cache=self.cache, progress=progress,
                                                        first_advance=first_advance)
        except SequenceFailure as failure:
            f = failure.failure
            advance = next(a for a, attempt in failure.attempts if attempt is f)
            releasing = f.report.binding == "stability" and kept_supports(plans, f.stage) is not None
            return Rejection(f.stage, f.report.binding, float(f.report.excess), f.report.detail, releasing, advance)
        required = float(self.params["min_margin_n"])
        for result in results:
            margin = float(result.report.stability.margin_n)
            if margin < required:
                return Rejection(result.plan.stage, "margin", required - margin,
                                 f"N: stability margin {margin:.1f} N, {required:g} N needed", False, advance)
        return results, advance, attempts

    # --- the edits that may repair a rejection -----------------------------------------------------
    def repairs(self, candidate: Candidate, rejection: Rejection) -> list[tuple[str, int, tuple, tuple]]:
        """(operator, stage, links, plan) for each edit that applies at the rejection's stage."""
        plan, f = candidate.plan, rejection.stage
        reason = rejection.reason()
        release_stages = []
        if rejection.releasing and releases(plan, f + 1):
            release_stages.append(f + 1)
        if releases(plan, f):
            release_stages.append(f)
        earlier = [k for k in range(f - 1, 0, -1) if releases(plan, k)]
        if earlier and not release_stages:
            release_stages.append(earlier[0])
        out = []
        for k in release_stages:
            link = (releases(plan, k),)
            out.append(("make_before_break", k, link, make_before_break(plan, k, reason)))
            out.append(("keep_support", k, link, keep_support(plan, k, reason)))
        transient = set(transient_stages(plan, float(self.params["transient_stage_s"])))
        for k in dict.fromkeys([f, *release_stages]):
            operator = "drop_transient_stage" if k in transient else "drop_stage"
            changed = sum(change(plan[k - 1], plan[k]), ()) if 0 < k < len(plan) else ()
            out.append((operator, k, changed, drop_stage(plan, k, reason)))
        for knee in ("LKnee", "RKnee"):
            placed = [k for k in range(1, min(f, len(plan) - 1) + 1)
                      if knee in plan[k].contacts and knee not in plan[k - 1].contacts]
            if placed and knee in plan[f].contacts:
                edited = set_mode(plan, placed[-1], knee, KNEE_ON_EDGE, reason)
                out.append(("knee_on_edge", placed[-1], (knee,), edited))
        for hand, elbow in FOREARM_OF.items():
            stage = plan[f] if f < len(plan) else None
            if stage is not None and hand in stage.contacts and elbow not in stage.contacts:
                out.append(("add_support", f, (elbow,), add_support(plan, f, elbow, stage.surface(hand), reason)))
        return [(op, k, links, p) for op, k, links, p in out if p is not None]

    def search(self, demonstrated: tuple[RobotStage, ...]) -> PlanResult:
        costs = {k: float(v) for k, v in self.params["costs"].items()}
        budget = int(self.params["max_candidates"])
        start = split_changes(demonstrated)
        progress_weight = float(self.params["progress_weight"])
        queue = [Candidate(0.0, 0, 0.0, start, ())]
        seen = {plan_signature(start)}
        rejected: list[tuple[Candidate, Rejection]] = []
        log = []
        order = 1
        with Progress("postures", total=len(start)) as progress:
            while queue and len(rejected) < budget:
                candidate = heapq.heappop(queue)
                progress.done, progress.total = 0, len(candidate.plan)
                outcome = self.evaluate(candidate.plan, candidate.first_advance, progress)
                lines = [e.line() for e in candidate.edits]
                if not isinstance(outcome, Rejection):
                    results, advance, attempts = outcome
                    margin = min(float(r.report.stability.margin_n) for r in results)
                    log.append((lines, "accepted"))
                    score = float(self.params["margin_weight_per_n"]) * margin - candidate.cost
                    return PlanResult(candidate.plan, candidate.edits, results, advance, attempts,
                                      len(rejected) + 1, round(score, 6), candidate.cost, log)
                rejected.append((candidate, outcome))
                log.append((lines, outcome.reason()))
                held = outcome.stage / len(candidate.plan)
                for operator, k, links, plan in self.repairs(candidate, outcome):
                    signature = plan_signature(plan)
                    if signature in seen:
                        continue
                    seen.add(signature)
                    edit = Edit(operator, k, tuple(links), outcome.reason())
                    cost = candidate.cost + costs[operator]
                    heapq.heappush(queue, Candidate(round(cost - progress_weight * held, 9), order, cost, plan,
                                                    candidate.edits + (edit,), outcome.foot_advance))
                    order += 1
        # the candidate that got furthest through its plan (the cheapest of those)
        best_candidate, best = max(rejected, key=lambda cr: (cr[1].stage / len(cr[0].plan), -cr[0].cost))
        raise StageError(f"no contact plan holds COMAN: best of {len(rejected)} candidates "
                         f"({len(best_candidate.edits)} edits) fails at {best.reason()}", stage="postures")


def plan_signature(plan: tuple[RobotStage, ...]) -> tuple:
    return tuple((s.contacts, s.surfaces, s.modes, s.hint_stage) for s in plan)
