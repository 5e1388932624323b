"""The stage postures C0..Cn solved in order, each from the one before.

Rules carried through the sequence:

- C0 is the start posture: both soles flat on the floor at their (looked-
  ahead) placements, the pelvis `start_distance` in front of the near face
  (a level-2 task on the pelvis's horizontal position), the C0 hint below.
- A support never moves between contact stages: the targets of Csup at stage k are
  exactly the targets the stage before placed its contacts on.
- A new contact's target comes from contact placement (placement.py), which
  starts from the scaled demonstrated reference.
- A link released at stage k (in Ck-1, not in Ck) gets a level-2 task
  lifting it `stage_release_lift_m` straight off the surface it left (a
  sole kept level): left to the posture task alone, a free foot swings into
  the near face as the body leans onto the obstacle, or far up and round,
  which leaves the transition a lift it cannot plan.
- A new contact that starts on the wrong side of its surface would have to
  pass through the obstacle; each new contact is first sent to an approach
  point `stage_approach_height_m` above its target (off the surface along its
  normal), then placed.
- Foot look-ahead: the feet placed at C0 stay until they are released (C5,
  C7 in the sample), and the late contact stages (a knee on top with the other sole
  on the floor) only reach with the feet close to the near face.  When a
  later stage fails, the whole sequence is solved again with both C0 feet
  moved `placement_foot_step_m` closer to the obstacle, up to
  `placement_foot_max_advance_m` from their references (and never closer
  than `placement_foot_clearance_m` of toe to the near face).  It goes on
  only while each step helps (a later failing stage, or the same stage
  missed by less): a stage the feet do not bind fails after two tries.
- Shift the weight before releasing: a stage whose next transition releases
  a contact (C4 -> C5 the left sole, C6 -> C7 the right one) must already
  be statically stable on the supports that transition keeps
  (`stage_release_margin_n`), so the transition's shift starts from a
  posture it can release from.  Failing that counts as the stage failing
  (shift_weight), and the look-ahead moves the feet; placement at such a
  stage searches for the targets that let the weight shift.
- Placement is greedy stage by stage: a target that helps stage k can leave
  a later stage j out of reach.  Then the sequence is solved again with the
  contact stages before j at their references and placement from j on (placement at
  j itself can still walk an unreachable reference into reach, e.g. a knee
  towards the near edge); only when that fails too do the feet move.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from mcplan.errors import StageError
from mcplan.progress import Progress
from schemas.retarget import CONTACT_REFS, POSTURE_HINTS
from stages.ik import FrameTask, PointTask
from stages.postures.evaluate import PostureJudge, PostureReport
from stages.postures.formulation import ContactStageProblem, LevelSolution, Target, solve_levels, touching_axis
from stages.postures.geometry import (FEET, collision_model, lookup_surface, sole_corners, stability_contacts,
                                      surfaces)
from stages.stability import StabilityEvaluator
from stages.stability.measure import GRAVITY


@dataclass
class PostureScene:
    """The robot in its obstacle scene with the stage's parameters."""

    robot: object
    params: dict                 # the postures: section
    model_params: dict           # the model: section
    obstacle_size: tuple
    start_distance: float

    def __post_init__(self):
        self.surfaces = surfaces(self.obstacle_size)
        self.collision = collision_model(self.robot, self.obstacle_size)
        self.corners = {foot: sole_corners(self.robot, foot) for foot in FEET}
        self.evaluator = StabilityEvaluator(self.robot.model, self.params["stability"],
                                            friction=float(self.model_params["friction"]))
        self.judge = PostureJudge(self.robot, self.collision, self.evaluator, self.corners, self.params)


@dataclass
class ContactStagePlan:
    """One row of the contacts stage, with this stage's references and hint."""

    stage: int
    contacts: list[str]
    support: list[str]
    added: list[str]
    reference: str | None
    weights: dict[str, float]
    surface_names: dict[str, str]
    refs: dict[str, np.ndarray]
    q_hint: np.ndarray
    key: tuple | None = None       # what the stage is made of (contact_plan.stage_plans); None: never cached


@dataclass
class ContactStageResult:
    plan: ContactStagePlan
    problem: ContactStageProblem
    solution: LevelSolution
    report: PostureReport
    reference_report: PostureReport | None   # the posture at the scaled reference targets (None: not solvable)
    reference_targets: dict[str, Target]
    solves: int = 1                          # IK solves spent on this stage (placement included)
    placement_moves: int = 0
    wall_s: float = 0.0                      # wall time of the stage (manifest only, never in an artifact)


def contact_stage_plans(robot, contact_stages: pd.DataFrame, refs: pd.DataFrame,
                        hints: pd.DataFrame) -> list[ContactStagePlan]:
    plans = []
    hint_rows = {int(r["contact_stage"]): r for _, r in hints.iterrows()}
    for _, row in contact_stages.sort_values("contact_stage").iterrows():
        k = int(row["contact_stage"])
        if k not in hint_rows:
            raise StageError(f"C{k}: no posture hint in {POSTURE_HINTS}", stage="postures")
        hint = hint_rows[k]
        q_hint = robot.q_from_joints((hint["base_x"], hint["base_y"], hint["base_z"]),
                                     (hint["base_qw"], hint["base_qx"], hint["base_qy"], hint["base_qz"]),
                                     {j: float(hint[j]) for j in robot.joint_names})
        contact_stage_refs = refs[refs["contact_stage"] == k]
        ref_points = {str(r["link"]): np.array([r["x"], r["y"], r["z"]], float)
                      for _, r in contact_stage_refs.iterrows()}
        contacts = [str(c) for c in row["contacts"]]
        missing = [c for c in contacts if c not in ref_points]
        if missing:
            raise StageError(f"C{k}: no contact reference for {', '.join(missing)} in {CONTACT_REFS}",
                             stage="postures")
        reference = row["reference_link"]
        plans.append(ContactStagePlan(
            stage=k, contacts=contacts, support=[str(c) for c in row["support"]],
            added=[str(c) for c in row["added"]],
            reference=None if reference is None or pd.isna(reference) else str(reference),
            weights={c: float(w) for c, w in zip(contacts, row["weights"])},
            surface_names={c: str(s) for c, s in zip(contacts, row["surfaces"])},
            refs=ref_points, q_hint=q_hint))
    return plans


def home_stance_width(robot) -> float:
    """Lateral distance of the soles in the home posture (m): the feet's motors clear each other there."""
    data = robot.forward(robot.home_q())
    return float(abs(robot.frame_position(data, "l_sole")[1] - robot.frame_position(data, "r_sole")[1]))


def start_targets(scene: PostureScene, plan: ContactStagePlan, foot_advance: float) -> dict[str, Target]:
    """C0's contacts: soles flat, facing +x, moved `foot_advance` towards the obstacle (toes kept clear),
    and spread symmetrically about their midpoint to at least the home stance width (a demonstrator's
    narrow stance scaled down puts COMAN's ankle motors into each other)."""
    params = scene.params
    toe = max(c[0] for c in scene.corners["LFoot"])
    clearance = float(params["placement_foot_clearance_m"])
    targets = {}
    for link in plan.contacts:
        surface = lookup_surface(scene.surfaces, plan.surface_names[link], plan.stage, link)
        point = surface.point(surface.coordinates(plan.refs[link]))
        if link in FEET:
            point[0] = min(point[0] + foot_advance, -clearance - toe)
            targets[link] = Target(link, surface, point, np.eye(3))
        else:
            targets[link] = Target(link, surface, point)
    if all(f in targets for f in FEET):
        left, right = targets["LFoot"].position, targets["RFoot"].position
        middle, half = 0.5 * (left[1] + right[1]), 0.5 * max(left[1] - right[1], home_stance_width(scene.robot))
        left[1], right[1] = middle + half, middle - half
    return targets


def pelvis_task(scene: PostureScene) -> PointTask:
    """C0: the pelvis `start_distance` in front of the near face, centred (height left to the posture)."""
    robot = scene.robot
    frame = robot.frame_id(robot.joint_links["root_joint"])
    weight = np.array([1.0, 1.0, 0.0])
    return PointTask("pelvis", float(scene.params["ik"]["task_gain"]), weight, frame_id=frame,
                     target=np.array([-scene.start_distance, 0.0, 0.0]))


def approach_problem(scene: PostureScene, problem: ContactStageProblem) -> ContactStageProblem:
    """The same stage with every new point contact lifted off its surface along the normal."""
    lift = float(scene.params["stage_approach_height_m"])
    lifted = {l: Target(l, t.surface, t.position + lift * t.surface.normal, t.rotation)
              for l, t in problem.new.items()}
    return problem.with_new(lifted)


def solve_contact_stage_problem(scene: PostureScene, problem: ContactStageProblem, q_start: np.ndarray,
                                approach: bool = True, max_iterations: int | None = None
                                ) -> tuple[LevelSolution, PostureReport, int]:
    """Solve one stage (with its approach point first when asked); returns (solution, report, solves)."""
    robot = scene.robot
    solves = 0
    q = q_start
    if approach and problem.new:
        q = solve_levels(robot, scene.collision, approach_problem(scene, problem), q, scene.params).q
        solves += 1
    solution = solve_levels(robot, scene.collision, problem, q, scene.params, max_iterations)
    report = scene.judge.evaluate(solution.q, problem)
    solves += 1
    if report.binding == "stability" and problem.com_level != 2:
        # no equilibrium: the hint leans too far; pull the CoM over the contacts at level 2
        raised = solve_levels(robot, scene.collision, problem.with_com_level(2), solution.q, scene.params,
                              max_iterations)
        raised_report = scene.judge.evaluate(raised.q, problem)
        solves += 1
        if raised_report.ok:
            solution, report = raised, raised_report
    if report.binding in ("support", "reach"):
        # the posture task can pull the body where the constraints no longer let level 1 (or 2) close its
        # error: settle the contacts alone, from there, without it
        settled = solve_levels(robot, scene.collision, problem, solution.q, scene.params, max_iterations,
                               with_posture=False)
        settled_report = scene.judge.evaluate(settled.q, problem)
        solves += 1
        if settled_report.ok or settled_report.excess < report.excess:
            solution, report = settled, settled_report
    return solution, report, solves


def initial_configuration(scene: PostureScene, plan: ContactStagePlan) -> np.ndarray:
    """C0 starts from the home posture at the start distance (the C0 hint then pulls at level 3)."""
    return scene.robot.home_q(x=-scene.start_distance)


class ContactStageFailure(Exception):
    """A stage whose best posture fails a check (carried up to the look-ahead loop)."""

    def __init__(self, stage: int, report: PostureReport, tried: str = "", results=()):
        self.stage, self.report, self.tried = stage, report, tried
        self.results = list(results)   # the contact stages solved before it
        super().__init__(f"C{stage}: {report.binding} not met by {report.excess:.4g} {report.detail}")


def release_tasks(scene: PostureScene, plan: ContactStagePlan, held: dict[str, Target]) -> list:
    """Level 2 for a link released at this stage: lifted `stage_release_lift_m` straight off the surface it
    left, weight `stage_release_weight`; a released sole also stays level (its full pose is the task).  The
    free limb thus neither swings into the obstacle while the body leans onto the remaining contacts nor
    leaves the transition a long way to plan: the lift is the transition's own first move."""
    lift = float(scene.params["stage_release_lift_m"])
    weight = float(scene.params["stage_release_weight"])
    gain = float(scene.params["ik"]["task_gain"])
    tasks = []
    for link, target in held.items():
        if link in plan.contacts:
            continue
        frame = scene.robot.contact_links[link].frame_id
        point = target.position + lift * target.surface.normal
        if target.rotation is not None:
            pose = pin.SE3(target.rotation, np.asarray(point, float))
            tasks.append(FrameTask(f"release {link}", gain, weight, frame_id=frame, target=pose))
        else:
            tasks.append(PointTask(f"release {link}", gain, weight, frame_id=frame, target=point))
    return tasks


def contact_stage_problem(scene: PostureScene, plan: ContactStagePlan,
                          held: dict[str, Target]) -> ContactStageProblem:
    supports = {link: held[link] for link in plan.support}
    return ContactStageProblem(plan.stage, plan.reference, supports, {}, plan.weights, plan.q_hint,
                               extra_level2=release_tasks(scene, plan, held))


def solve_contact_stage(scene: PostureScene, plan: ContactStagePlan, held: dict[str, Target], q_start: np.ndarray,
                        place: bool = True, keep: list[str] | None = None) -> ContactStageResult:
    """One stage k > 0: supports held, new contacts placed (pattern search), posture towards the hint.
    With `keep` (the next transition releases a contact) every trial posture also shifts its weight onto
    the kept supports (shift_weight), and placement searches for the targets that let it."""
    from stages.postures.placement import make_region, place_contacts

    problem = contact_stage_problem(scene, plan, held)
    missing = [l for l in plan.support if l not in held]
    if missing:
        raise StageError(f"C{plan.stage}: support {', '.join(missing)} was not placed in an earlier stage",
                         stage="postures")
    regions = {link: make_region(scene.robot, scene.params, link,
                                 lookup_surface(scene.surfaces, plan.surface_names[link], plan.stage, link),
                                 plan.refs[link], problem.supports) for link in plan.added}
    def solve(prob, q, approach, short=False):
        cap = int(scene.params["placement_max_iterations"]) if short else None
        solution, report, solves = solve_contact_stage_problem(scene, prob, q, approach, cap)
        if keep is None:
            return solution, report, solves
        solution, report, shifts = shift_weight(scene, prob, solution, report, keep, cap)
        return solution, report, solves + shifts

    placed = place_contacts(scene.params, problem, regions, q_start, solve, rounds=None if place else 0)
    result = ContactStageResult(plan, placed.problem, placed.solution, placed.report, placed.reference_report,
                         placed.reference_targets, placed.solves, placed.moves)
    if keep is not None and not result.report.ok and result.report.binding == "stability":
        # the placed targets' posture misses the release margin: further CoM targets, towards the middle
        solution, report, shifts = shift_weight(scene, result.problem, result.solution,
                                                scene.judge.evaluate(result.solution.q, result.problem), keep,
                                                fractions=scene.params["stage_release_com_blends"])
        result.solution, result.report, result.solves = solution, report, result.solves + shifts
    return result


def solve_start(scene: PostureScene, plan: ContactStagePlan, foot_advance: float,
                keep: list[str] | None = None) -> ContactStageResult:
    targets = start_targets(scene, plan, foot_advance)
    problem = ContactStageProblem(plan.stage, plan.reference, targets, {}, plan.weights, plan.q_hint,
                                  extra_level2=[pelvis_task(scene)])
    solution, report, solves = solve_contact_stage_problem(scene, problem, initial_configuration(scene, plan), False)
    if keep is not None:
        solution, report, shifts = shift_weight(scene, problem, solution, report, keep,
                                                fractions=scene.params["stage_release_com_blends"])
        solves += shifts
    return ContactStageResult(plan, problem, solution, report, report if report.ok else None, {}, solves)


def kept_supports(plans: list[ContactStagePlan], index: int) -> list[str] | None:
    """Csup of the transition out of stage `index` when that transition releases a contact, else None."""
    if index + 1 >= len(plans):
        return None
    here, after = plans[index], plans[index + 1]
    released = set(here.contacts) - set(after.contacts)
    return [l for l in here.contacts if l in after.contacts] if released else None


def kept_contacts(scene: PostureScene, q: np.ndarray, problem: ContactStageProblem, links: list[str]):
    data = scene.robot.forward(q)
    links_on = {l: problem.targets[l].surface for l in links}
    return stability_contacts(scene.robot, data, links_on, scene.corners)


def hull_entry(points: np.ndarray, p: np.ndarray, depth: float) -> np.ndarray:
    """The point `depth` inside the points' horizontal convex hull nearest to p, reached by stepping in
    along the inward normal of the most violated edge (for contacts on horizontal surfaces that hull is
    where the CoM balances); the centre when the hull is degenerate."""
    centre = points.mean(axis=0)
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return centre
    normals, offsets = hull.equations[:, :2], hull.equations[:, 2]   # n.x + b <= 0 inside, n outward unit
    target = np.asarray(p, float).copy()
    for _ in range(4 * len(normals)):
        excess = normals @ target + offsets + depth
        worst = int(np.argmax(excess))
        if excess[worst] <= 1e-9:
            return target
        target = target - excess[worst] * normals[worst]
    return centre


def hull_outside(points: np.ndarray, p: np.ndarray) -> float:
    """How far p lies outside the points' horizontal convex hull (m, 0 inside or degenerate)."""
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return 0.0
    return float(max(0.0, np.max(hull.equations[:, :2] @ p + hull.equations[:, 2])))


def release_shortfall(scene: PostureScene, q: np.ndarray, problem: ContactStageProblem, keep: list[str]) -> float:
    """N by which posture q misses `stage_release_margin_n` on the kept supports (<= 0: it has it).

    Without any equilibrium there the shortfall grows with the CoM's distance d outside the kept contacts'
    hull as the push that would tip a point mass that far, W d / h (h the CoM's height above the contacts),
    so that the placement search can walk a contact towards a posture that balances."""
    required = float(scene.params["stage_release_margin_n"])
    contacts = kept_contacts(scene, q, problem, keep)
    result = scene.evaluator.evaluate(q, contacts)
    if result.feasible:
        return required - float(result.margin_n)
    com = scene.judge.kin.update(q).com()
    points = np.array([c.position for c in contacts])
    height = max(float(com[2] - points[:, 2].mean()), 0.05)
    weight = float(scene.robot.mass) * GRAVITY
    return required + weight * hull_outside(points[:, :2], com[:2]) / height


def with_release_verdict(report: PostureReport, shortfall: float, keep: list[str], required: float):
    """The report of an otherwise accepted posture, failed on stability when it misses the release margin."""
    if not report.ok or shortfall <= 0.0:
        return report
    detail = (f"N: stability margin on {', '.join(keep)} (the supports the next transition keeps) "
              f"{required - shortfall:.1f} N, {required:g} N needed")
    return PostureReport(**{**report.__dict__, "checks": dict(report.checks, stability=False),
                            "binding": "stability", "excess": float(shortfall), "detail": detail})


def shift_weight(scene: PostureScene, problem: ContactStageProblem, solution: LevelSolution, report: PostureReport,
                 keep: list[str], max_iterations: int | None = None, fractions=()):
    """Shift the weight before releasing: from an accepted posture lacking the release margin on the kept
    supports, solve the stage again with the CoM task beside the posture (weight `stage_release_com_weight`), pulled to the
    point `stage_release_inset_m` inside the kept supports' hull nearest the CoM (then the `fractions` of
    the way from there to their middle).  Returns (solution, report, solves): the first target whose
    posture passes every check with the margin, else the one missing it least (failed on stability)."""
    required = float(scene.params["stage_release_margin_n"])
    shortfall = release_shortfall(scene, solution.q, problem, keep)
    if not report.ok or shortfall <= 0.0:
        return solution, with_release_verdict(report, shortfall, keep, required), 0
    q = solution.q
    points = np.array([c.position[:2] for c in kept_contacts(scene, q, problem, keep)])
    entry = hull_entry(points, scene.judge.kin.update(q).com()[:2], float(scene.params["stage_release_inset_m"]))
    targets = [entry] + [entry + float(f) * (points.mean(axis=0) - entry) for f in fractions]
    best = (shortfall, solution, with_release_verdict(report, shortfall, keep, required))
    for target in targets:
        shifted = solve_levels(scene.robot, scene.collision, problem.with_com_target(target), q, scene.params,
                               max_iterations)
        shifted_report = scene.judge.evaluate(shifted.q, problem)
        if not shifted_report.ok:
            continue
        missing = release_shortfall(scene, shifted.q, problem, keep)
        if missing < best[0]:
            best = (missing, shifted, with_release_verdict(shifted_report, missing, keep, required))
        if missing <= 0.0:
            break
    return best[1], best[2], len(targets)


def solve_all(scene: PostureScene, plans: list[ContactStagePlan], foot_advance: float = 0.0,
              place_from: int = 1, progress=None, cache: dict | None = None) -> list[ContactStageResult]:
    """Every stage in order; raises ContactStageFailure at the first stage whose posture fails a check.
    ``progress`` (mcplan.progress.Progress) shows the furthest stage solved so far.  ``cache`` (a dict
    kept across calls) reuses the stages of a plan that start like one solved before: a stage's result
    depends only on the stages up to it, the next one (does it release?), the feet and the placement."""
    results = []
    held: dict[str, Target] = {}
    q = None
    for index, plan in enumerate(plans):
        key = prefix_key(plans, index, foot_advance, place_from) if cache is not None else None
        if key is not None and key in cache:
            result = cache[key]
        else:
            started = time.perf_counter()
            keep = kept_supports(plans, index)
            if not results:
                result = solve_start(scene, plan, foot_advance, keep)
            else:
                result = solve_contact_stage(scene, plan, held, q, plan.stage >= place_from, keep)
            result.wall_s = time.perf_counter() - started
            if key is not None:
                cache[key] = result
        if not result.report.ok:
            raise ContactStageFailure(plan.stage, result.report, results=results)
        results.append(result)
        held = with_held_poses(scene, result.problem.targets, plan.added, result.solution.q)
        q = result.solution.q
        if progress is not None and len(results) > progress.done:
            progress.advance(len(results) - progress.done, note=f"C{plan.stage}")
    return results


def prefix_key(plans: list[ContactStagePlan], index: int, foot_advance: float, place_from: int):
    """The cache key of stage `index`'s result, None when a stage up to it has no key."""
    keys = [p.key for p in plans[:index + 2]]
    if any(k is None for k in keys):
        return None
    return (round(foot_advance, 9), tuple(p.stage >= place_from for p in plans[:index + 1]), tuple(keys))


def with_held_poses(scene: PostureScene, targets: dict[str, Target], added: list[str],
                    q: np.ndarray) -> dict[str, Target]:
    """The targets the next stage holds: a link of `held_pose_links` just placed as a point keeps the rotation
    its contact frame reached in posture q; later stages keep its shin's heading on the surface as a level of
    its own under the new contacts (formulation.held_heading_tasks).  A shin lying on the table touches along
    its length and cannot swivel about the knee point without sliding the rest of it across the table."""
    links = set(scene.params["held_pose_links"]) & set(added)
    if not links:
        return targets
    data = scene.robot.forward(q)
    out = dict(targets)
    for link in sorted(links):
        target = targets[link]
        if target.rotation is None:
            rotation = data.oMf[scene.robot.contact_links[link].frame_id].rotation.copy()
            out[link] = Target(link, target.surface, np.array(target.position, float), rotation)
    return out


def foot_advances(params: dict) -> list[float]:
    step, furthest = float(params["placement_foot_step_m"]), float(params["placement_foot_max_advance_m"])
    count = int(np.floor(furthest / step + 1e-9)) if step > 0 else 0
    return [k * step for k in range(count + 1)]


class SequenceFailure(StageError):
    """No foot look-ahead or placement order solves every stage: the attempt that got furthest (the first
    of those), whose binding check is the informative one."""

    def __init__(self, failure: ContactStageFailure, attempts: list):
        self.failure, self.attempts = failure, attempts
        tried = ", ".join(f"{a * 100:.0f} cm {f.tried}: C{f.stage} {f.report.binding}" for a, f in attempts)
        super().__init__(f"C{failure.stage} cannot be solved: {failure.report.binding} not met by "
                         f"{failure.report.excess:.4g} {failure.report.detail} (tried with the C0 feet moved "
                         f"towards the obstacle by {tried})", stage="postures")


def solve_sequence(scene: PostureScene, plans: list[ContactStagePlan], place: bool = True, cache: dict | None = None,
                   progress=None, first_advance: float = 0.0):
    """The look-ahead loop over C0's foot placement, from `first_advance` on; returns (results, foot_advance,
    attempts), raises SequenceFailure when every attempt fails."""
    advances = [a for a in foot_advances(scene.params) if a >= first_advance - 1e-9]
    if progress is not None:
        return _solve_sequence(scene, plans, place, progress, cache, advances)
    with Progress("postures", total=len(plans)) as bar:
        return _solve_sequence(scene, plans, place, bar, cache, advances)


def _solve_sequence(scene: PostureScene, plans: list[ContactStagePlan], place: bool, progress, cache, advances):
    attempts, best = [], None
    for advance in advances:
        place_from = 1 if place else len(plans)
        while True:
            try:
                return solve_all(scene, plans, advance, place_from, progress, cache), advance, attempts
            except ContactStageFailure as failure:
                failure.tried = f"placing from C{place_from}" if place_from < len(plans) else "unplaced"
                attempts.append((advance, failure))
                if failure.stage <= place_from:
                    break
                place_from = failure.stage  # keep the contact stages before it at their references
        if attempts[-1][1].stage == 0:
            break
        # moving the feet further only helps while it helps: a later failing stage, or the same one missed by less
        progress_here = max((f.stage, -f.report.excess) for a, f in attempts if a == advance)
        if best is not None and progress_here <= best:
            break
        best = progress_here
    _advance, failure = max(attempts, key=lambda attempt: attempt[1].stage)
    raise SequenceFailure(failure, attempts)
