"""The stage postures C0..Cn solved in order, each from the one before.

Rules carried through the sequence:

- C0 is the start posture: both soles flat on the floor at their (looked-
  ahead) placements, the pelvis `start_distance` in front of the near face
  (a level-2 task on the pelvis's horizontal position), the C0 hint below.
- A support never moves between stages: the targets of Csup at stage k are
  exactly the targets the stage before placed its contacts on.
- A new contact's target comes from contact placement (placement.py), which
  starts from the scaled demonstrated reference.
- A link released at stage k (in Ck-1, not in Ck) gets a weak level-2 task
  lifting it `stage_approach_height_m` off the surface it left: left to the
  posture task alone, a free foot swings into the near face as the body
  leans onto the obstacle.
- A new contact that starts on the wrong side of its surface would have to
  pass through the obstacle; each new contact is first sent to an approach
  point `stage_approach_height_m` above its target (off the surface along its
  normal), then placed.
- Foot look-ahead: the feet placed at C0 stay until they are released (C5,
  C7 in the sample), and the late stages (a knee on top with the other sole
  on the floor) only reach with the feet close to the near face.  When a
  later stage fails, the whole sequence is solved again with both C0 feet
  moved `placement_foot_step_m` closer to the obstacle, up to
  `placement_region_m` from their references (and never closer than
  `placement_foot_clearance_m` of toe to the near face).
- Placement is greedy stage by stage: a target that helps stage k can leave
  a later stage j out of reach.  Then the sequence is solved again with the
  stages before j at their references and placement from j on (placement at
  j itself can still walk an unreachable reference into reach, e.g. a knee
  towards the near edge); only when that fails too do the feet move.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from mcplan.errors import StageError
from stages.ik import PointTask
from stages.postures.evaluate import PostureJudge, PostureReport
from stages.postures.formulation import LevelSolution, StageProblem, Target, solve_levels
from stages.postures.geometry import FEET, collision_model, lookup_surface, sole_corners, surfaces
from stages.stability import StabilityEvaluator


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
class StagePlan:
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


@dataclass
class StageResult:
    plan: StagePlan
    problem: StageProblem
    solution: LevelSolution
    report: PostureReport
    reference_report: PostureReport | None   # the posture at the scaled reference targets (None: not solvable)
    reference_targets: dict[str, Target]
    solves: int = 1                          # IK solves spent on this stage (placement included)
    placement_moves: int = 0
    wall_s: float = 0.0                      # wall time of the stage (manifest only, never in an artifact)


def stage_plans(robot, stages: pd.DataFrame, refs: pd.DataFrame, hints: pd.DataFrame) -> list[StagePlan]:
    plans = []
    hint_rows = {int(r["stage"]): r for _, r in hints.iterrows()}
    for _, row in stages.sort_values("stage").iterrows():
        k = int(row["stage"])
        if k not in hint_rows:
            raise StageError(f"C{k}: no posture hint in posture_hints.parquet", stage="postures")
        hint = hint_rows[k]
        q_hint = robot.q_from_joints((hint["base_x"], hint["base_y"], hint["base_z"]),
                                     (hint["base_qw"], hint["base_qx"], hint["base_qy"], hint["base_qz"]),
                                     {j: float(hint[j]) for j in robot.joint_names})
        stage_refs = refs[refs["stage"] == k]
        ref_points = {str(r["link"]): np.array([r["x"], r["y"], r["z"]], float) for _, r in stage_refs.iterrows()}
        contacts = [str(c) for c in row["contacts"]]
        missing = [c for c in contacts if c not in ref_points]
        if missing:
            raise StageError(f"C{k}: no contact reference for {', '.join(missing)} in contact_refs.parquet",
                             stage="postures")
        reference = row["reference_link"]
        plans.append(StagePlan(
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


def start_targets(scene: PostureScene, plan: StagePlan, foot_advance: float) -> dict[str, Target]:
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


def approach_problem(scene: PostureScene, problem: StageProblem) -> StageProblem:
    """The same stage with every new point contact lifted off its surface along the normal."""
    lift = float(scene.params["stage_approach_height_m"])
    lifted = {l: Target(l, t.surface, t.position + lift * t.surface.normal, t.rotation)
              for l, t in problem.new.items()}
    return problem.with_new(lifted)


def solve_stage_problem(scene: PostureScene, problem: StageProblem, q_start: np.ndarray,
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


def initial_configuration(scene: PostureScene, plan: StagePlan) -> np.ndarray:
    """C0 starts from the home posture at the start distance (the C0 hint then pulls at level 3)."""
    return scene.robot.home_q(x=-scene.start_distance)


class StageFailure(Exception):
    """A stage whose best posture fails a check (carried up to the look-ahead loop)."""

    def __init__(self, stage: int, report: PostureReport, tried: str = "", results=()):
        self.stage, self.report, self.tried = stage, report, tried
        self.results = list(results)   # the stages solved before it
        super().__init__(f"C{stage}: {report.binding} not met by {report.excess:.4g} {report.detail}")


def release_tasks(scene: PostureScene, plan: StagePlan, held: dict[str, Target]) -> list:
    """Level 2 for a link released at this stage: its contact frame lifted `stage_approach_height_m` off the
    surface it left, weight `stage_release_weight`, so the free limb does not swing into the obstacle while
    the body leans onto the remaining contacts."""
    lift = float(scene.params["stage_approach_height_m"])
    weight = float(scene.params["stage_release_weight"])
    gain = float(scene.params["ik"]["task_gain"])
    return [PointTask(f"release {link}", gain, weight, frame_id=scene.robot.contact_links[link].frame_id,
                      target=target.position + lift * target.surface.normal)
            for link, target in held.items() if link not in plan.contacts]


def stage_problem(scene: PostureScene, plan: StagePlan, held: dict[str, Target]) -> StageProblem:
    supports = {link: held[link] for link in plan.support}
    return StageProblem(plan.stage, plan.reference, supports, {}, plan.weights, plan.q_hint,
                        extra_level2=release_tasks(scene, plan, held))


def solve_stage(scene: PostureScene, plan: StagePlan, held: dict[str, Target], q_start: np.ndarray,
                place: bool = True) -> StageResult:
    """One stage k > 0: supports held, new contacts placed (pattern search), posture towards the hint."""
    from stages.postures.placement import make_region, place_contacts

    problem = stage_problem(scene, plan, held)
    missing = [l for l in plan.support if l not in held]
    if missing:
        raise StageError(f"C{plan.stage}: support {', '.join(missing)} was not placed in an earlier stage",
                         stage="postures")
    regions = {link: make_region(scene.robot, scene.params, link,
                                 lookup_surface(scene.surfaces, plan.surface_names[link], plan.stage, link),
                                 plan.refs[link], problem.supports) for link in plan.added}
    placed = place_contacts(scene.params, problem, regions, q_start,
                            lambda prob, q, approach, short=False: solve_stage_problem(
                                scene, prob, q, approach,
                                int(scene.params["placement_max_iterations"]) if short else None),
                            rounds=None if place else 0)
    return StageResult(plan, placed.problem, placed.solution, placed.report, placed.reference_report,
                       placed.reference_targets, placed.solves, placed.moves)


def solve_start(scene: PostureScene, plan: StagePlan, foot_advance: float) -> StageResult:
    targets = start_targets(scene, plan, foot_advance)
    problem = StageProblem(plan.stage, plan.reference, targets, {}, plan.weights, plan.q_hint,
                           extra_level2=[pelvis_task(scene)])
    solution, report, solves = solve_stage_problem(scene, problem, initial_configuration(scene, plan), False)
    return StageResult(plan, problem, solution, report, report if report.ok else None, {}, solves)


def solve_all(scene: PostureScene, plans: list[StagePlan], foot_advance: float = 0.0,
              place_from: int = 1) -> list[StageResult]:
    """Every stage in order; raises StageFailure at the first stage whose posture fails a check."""
    results = []
    held: dict[str, Target] = {}
    q = None
    for plan in plans:
        started = time.perf_counter()
        if not results:
            result = solve_start(scene, plan, foot_advance)
        else:
            result = solve_stage(scene, plan, held, q, plan.stage >= place_from)
        result.wall_s = time.perf_counter() - started
        if not result.report.ok:
            raise StageFailure(plan.stage, result.report, results=results)
        results.append(result)
        held = result.problem.targets
        q = result.solution.q
    return results


def foot_advances(params: dict) -> list[float]:
    step, region = float(params["placement_foot_step_m"]), float(params["placement_region_m"])
    count = int(np.floor(region / step + 1e-9)) if step > 0 else 0
    return [k * step for k in range(count + 1)]


def solve_sequence(scene: PostureScene, plans: list[StagePlan], place: bool = True):
    """The look-ahead loop over C0's foot placement; returns (results, foot_advance, attempts)."""
    attempts = []
    for advance in foot_advances(scene.params):
        place_from = 1 if place else len(plans)
        while True:
            try:
                return solve_all(scene, plans, advance, place_from), advance, attempts
            except StageFailure as failure:
                failure.tried = f"placing from C{place_from}" if place_from < len(plans) else "unplaced"
                attempts.append((advance, failure))
                if failure.stage <= place_from:
                    break
                place_from = failure.stage  # keep the stages before it at their references
        if attempts[-1][1].stage == 0:
            break
    # report the attempt that got furthest (the first of those): its binding check is the informative one
    advance, failure = max(attempts, key=lambda attempt: attempt[1].stage)
    tried = ", ".join(f"{a * 100:.0f} cm {f.tried}: C{f.stage} {f.report.binding}" for a, f in attempts)
    raise StageError(f"C{failure.stage} cannot be solved: {failure.report.binding} not met by "
                     f"{failure.report.excess:.4g} {failure.report.detail} (tried with the C0 feet moved "
                     f"towards the obstacle by {tried})", stage="postures")
