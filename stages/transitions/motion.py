"""The whole motion: hold C0, then for every transition its phases and the hold of the stage entered.

`plan_motion` returns a `Motion`: one row per sample at rate_hz, time from 0,
with the stage, phase, active contacts, moving link, transition label and the
configuration, plus the per-sample metrics of checks.py (already checked).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mcplan.errors import StageError
from mcplan.progress import Progress

from stages.stability import StabilityEvaluator
from stages.transitions.checks import Metrics, check, first_failure, measure
from stages.transitions.geometry import World
from stages.transitions.phases import Segment, TransitionPlanner
from stages.transitions.timing import time_phase
from stages.transitions.tracking import Tracker


@dataclass
class Motion:
    time_s: np.ndarray
    contact_stage: np.ndarray
    phase: list[str]
    contacts: list[dict]          # per sample: active link -> surface
    moving_link: list[str]
    transition: list[str]         # "C2->C3", "" for the first hold
    moving_surface: list[str]     # the surface the moving link is placed on, "" when none
    q: np.ndarray                 # (T, nq)
    metrics: Metrics | None = None
    error: StageError | None = None   # with plan_motion(partial=True): the transition that failed


class MotionBuilder:
    def __init__(self, params: dict, model: pin.Model):
        self.params = params
        self.model = model
        self.data = model.createData()
        self.rate = float(params["rate_hz"])
        columns = ("contact_stage", "phase", "contacts", "moving_link", "transition", "moving_surface", "q")
        self.rows = {k: [] for k in columns}

    def add(self, q_samples, stage, phase, contacts, moving, transition, moving_surface=""):
        for q in q_samples:
            self.rows["q"].append(q)
            self.rows["contact_stage"].append(stage)
            self.rows["phase"].append(phase)
            self.rows["contacts"].append(dict(contacts))
            self.rows["moving_link"].append(moving)
            self.rows["transition"].append(transition)
            self.rows["moving_surface"].append(moving_surface)

    def com_path(self, configurations) -> np.ndarray:
        """The horizontal centre of mass (n, 2) of configurations (n, nq)."""
        return np.array([pin.centerOfMass(self.model, self.data, q, False)[:2] for q in configurations])

    def hold(self, spec, transition: str, include_first: bool):
        n = int(round(float(self.params["hold_s"]) * self.rate))
        samples = [spec.q.copy()] * (n + (1 if include_first else 0))
        self.add(samples, spec.stage, "hold", spec.surfaces, "", transition)

    def segment(self, segment: Segment, lower, upper):
        samples = time_phase(segment.nodes, self.params, lower, upper, com_of=self.com_path)
        if samples is not None:
            self.add(samples, segment.stage, segment.phase, segment.contacts, segment.moving_link,
                     segment.transition, segment.moving_surface)
        return 0 if samples is None else len(samples)

    def motion(self) -> Motion:
        n = len(self.rows["q"])
        return Motion(time_s=np.round(np.arange(n) / self.rate, 9),
                      contact_stage=np.array(self.rows["contact_stage"], np.int32),
                      phase=self.rows["phase"], contacts=self.rows["contacts"],
                      moving_link=self.rows["moving_link"], transition=self.rows["transition"],
                      moving_surface=self.rows["moving_surface"],
                      q=np.array(self.rows["q"]))


def plan_motion(robot, specs, obstacle_size, params: dict, postures_params: dict, model_params: dict,
                partial: bool = False) -> Motion:
    """The checked motion through every stage (a StageError names the failing transition and phase).

    With ``partial``, a failing transition (one that cannot be planned, or whose samples fail a check) ends
    the motion instead: the stages before it are returned (checked) with the error in Motion.error (for tests
    and diagnosis; the stage never writes a partial plan).
    """
    world = World(robot, tuple(float(v) for v in obstacle_size))
    tracker = Tracker(world, params, postures_params)
    evaluator = StabilityEvaluator(robot.model, postures_params["stability"], friction=float(model_params["friction"]),
                                   effort_limit=robot.effort_limit)
    planner = TransitionPlanner(world, tracker, evaluator, params)
    builder = MotionBuilder(params, robot.model)
    builder.hold(specs[0], "", include_first=True)
    anchors = {link: planner.frame_pose(specs[0].q, link) for link in specs[0].contacts}
    q = specs[0].q.copy()
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    error = None
    with Progress("transitions", total=len(specs) - 1) as bar:
        for before, after in zip(specs[:-1], specs[1:]):
            try:
                segments, anchors = planner.plan(before, after, q, anchors)
            except StageError as exc:
                if not partial:
                    raise
                error = exc
                break
            for segment in segments:
                builder.segment(segment, lower, upper)
            builder.hold(after, segments[-1].transition, include_first=False)
            q = after.q.copy()
            # the hold is at q*: the next transition holds the contacts where q* has them
            anchors = {link: planner.frame_pose(q, link) for link in after.contacts}
            bar.advance(note=f"C{before.stage}->C{after.stage}")
    motion = builder.motion()
    motion.metrics = measure(world, evaluator, motion.q, motion.contacts, motion.phase, motion.moving_link,
                             motion.moving_surface)
    motion.error = error
    try:
        check(motion.metrics, params, tracker.self_safety, motion.transition, motion.phase, motion.time_s)
    except StageError as exc:
        if not partial:
            raise
        motion = before_transition(motion, motion.transition[first_failure(
            motion.metrics, params, tracker.self_safety)[0]])
        motion.error = exc
    return motion


def before_transition(motion: Motion, transition: str) -> Motion:
    """The motion up to (without) the first sample of ``transition``: with partial=True a sample that fails a
    check ends the motion before the transition it belongs to, like a transition that cannot be planned."""
    end = motion.transition.index(transition) if transition else 0
    cut = slice(0, end)
    metrics = Metrics(**{name: values[cut] for name, values in vars(motion.metrics).items()})
    return Motion(time_s=motion.time_s[cut], contact_stage=motion.contact_stage[cut], phase=motion.phase[cut],
                  contacts=motion.contacts[cut], moving_link=motion.moving_link[cut],
                  transition=motion.transition[cut], moving_surface=motion.moving_surface[cut], q=motion.q[cut],
                  metrics=metrics)
