"""The phases of one contact transition Ci -> Ci+1, each an IK-tracked motion.

    shift   all of Ci held; the horizontal CoM moves to a transition CoM at which the
            posture is statically stable on Csup alone (margin >= shift_margin_n).  Tried
            targets, first acceptable wins: the points of the Csup contacts' horizontal hull
            nearest to the goal posture's and to the current CoM (shift_inset_m inside), then
            blends from the goal posture's CoM (then the current one) towards the centre of
            the Csup contacts.  The CoM stays there until the new contact is made.  A
            transition that only releases contacts takes the target of largest margin, with
            the posture task towards q*_{i+1} (otherwise towards q*_i: the new link's limb
            stays where it is).
    lift    Csup held, CoM held; a released link rises lift_m along its surface normal
            (and a new link whose limb starts closer than clearance_m to the scene
            first rises straight up, its limb pushed out to clearance_m on the way).
    move    the new link's contact frame follows a polyline: up to a safe height
            (over_edge_m above the obstacle top when it crosses onto it), across to
            above its target, down to approach_m along the target's normal; the
            limb keeps clearance_m from obstacle and floor.
    place   the body settles into the pre-place posture (CoM and posture interpolated),
            then the link goes down along the normal onto the target; its touching shape
            may now touch the surface.
    settle  all of Ci+1 held; the body moves to q*_{i+1}.
    hold    q*_{i+1} kept for hold_s (motion.py).

Place and settle of the last new contact are planned backwards from q*_{i+1}
(reach_goal): from q*, with every contact of Ci+1 held where q* has it, the CoM
goes back to the transition CoM (settle reversed), then the link rises
approach_m along its normal (place reversed).  A transition that only releases
contacts is planned backwards too (release: from q* the released link is brought
back onto where it rests with the CoM held; that posture is the shift's target),
falling back to forward shift / lift / settle.  The motion then ends exactly at
the stage posture and each contact is made exactly where q* makes it.

In every phase a limb out of contact through the whole transition (a foot released
earlier, while nothing on its leg touches or moves) keeps free_clearance_m from
obstacle and floor: on its servos alone it sags a centimetre or two in physics.

A phase that would not move (e.g. no shift needed) is left out.  Failures are
StageErrors naming the transition and the phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from types import SimpleNamespace

from scipy.spatial import ConvexHull, QhullError

from mcplan.errors import StageError
from stages.ik import CollisionModel
from stages.transitions.geometry import surface_normal
from stages.transitions.tracking import PhaseSpec, Tracker


@dataclass
class Segment:
    """One phase's geometric path: configurations from its start to its end."""

    phase: str
    stage: int
    contacts: dict[str, str]   # active contact link -> its surface
    moving_link: str
    nodes: list[np.ndarray]
    transition: str = ""
    moving_surface: str = ""       # the surface the moving link is placed on ("" when none)


def set_moving(tasks: dict, link: str, pose: pin.SE3) -> None:
    """Move the target of a moving link (a sole's frame task or a point contact's tasks)."""
    task = tasks["moving"][link]
    if hasattr(task, "set_target"):
        task.set_target(pose)
    else:
        task.target = pose.copy()


def inside_hull(points: np.ndarray, p: np.ndarray, inset: float) -> np.ndarray:
    """The point of the contacts' horizontal convex hull nearest to p, moved ``inset`` towards the hull's
    centre (for contacts on horizontal surfaces the static-equilibrium region of the CoM is this hull)."""
    centre = points.mean(axis=0)
    try:
        hull = points[ConvexHull(points).vertices]
    except (QhullError, ValueError):  # fewer than three distinct points, or all on a line
        return centre.copy()
    edges = list(zip(hull, np.roll(hull, -1, axis=0)))
    inside = all((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0 for a, b in edges)
    if inside:
        nearest = p.copy()
    else:
        candidates = []
        for a, b in edges:
            s = np.clip((p - a) @ (b - a) / max((b - a) @ (b - a), 1e-12), 0.0, 1.0)
            candidates.append(a + s * (b - a))
        nearest = min(candidates, key=lambda c: np.linalg.norm(c - p))
    towards = centre - nearest
    length = np.linalg.norm(towards)
    if inside or length < 1e-9:
        return nearest
    return nearest + towards * min(1.0, inset / length)


def polyline(points: list[np.ndarray], step: float) -> list[np.ndarray]:
    """Points along a polyline every ``step`` metres (ends included, the first point left out)."""
    out = []
    for a, b in zip(points[:-1], points[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.extend(a + (b - a) * k / n for k in range(1, n + 1))
    return out


class TransitionPlanner:
    def __init__(self, world, tracker: Tracker, evaluator, params: dict):
        self.world = world
        self.robot = world.robot
        self.model = world.robot.model
        self.data = self.model.createData()
        self.tracker = tracker
        self.evaluator = evaluator
        self.params = params

    # -- kinematic helpers --------------------------------------------------------------------
    def forward(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data

    def frame_pose(self, q, link) -> pin.SE3:
        return self.forward(q).oMf[self.robot.contact_links[link].frame_id].copy()

    def com(self, q) -> np.ndarray:
        return pin.centerOfMass(self.model, self.data, q, False).copy()

    def stability(self, q, surfaces: dict[str, str]):
        data = self.forward(q)
        return self.evaluator.evaluate(q, self.world.stability_contacts(data, surfaces))

    def limb_clearance(self, q, links, exclude: set[str]) -> float:
        """Smallest distance of the limbs' shapes (without ``exclude``) to obstacle and floor."""
        shapes = [s for link in links for s in self.world.limb_shapes(link) if s not in exclude]
        if not shapes:
            return np.inf
        collision = CollisionModel(self.world.shapes, self.world.obstacles, [],
                                   [(s, o.name) for s in shapes for o in self.world.obstacles])
        self.forward(q)
        collision.place(SimpleNamespace(data=self.data))
        return collision.obstacle_distances().minimum()

    # -- the transition -------------------------------------------------------------------------
    def plan(self, before, after, q: np.ndarray, anchors: dict[str, pin.SE3]):
        """Segments of the transition into ``after``, ending at after.q; returns (segments, anchors)."""
        name = f"C{before.stage}->C{after.stage}"
        support = {l: before.surfaces[l] for l in after.support}
        self.tracker.free_links = tuple(l for l in self.world.robot.contact_links
                                        if l not in before.contacts and l not in after.contacts)
        if after.removed and not after.added:
            try:
                segments = self.release(name, before, after, q, anchors, support)
            except StageError:
                segments = None  # planned forwards below (shift candidates, lift, settle)
            if segments:
                for link in after.removed:
                    anchors.pop(link, None)
                return segments, anchors
        segments = []
        q, com_target, segment = self.shift(name, before, after, q, anchors, support)
        if segment:
            segments.append(segment)
        supports = {l: anchors[l] for l in after.support}
        parked = {}
        if after.removed:
            lifted = {l: before.surfaces[l] for l in after.removed}
            segment = self.lift(name, after, q, supports, support, lifted, com_target)
            segments.append(segment)
            q = segment.nodes[-1]
            parked = {l: self.frame_pose(q, l) for l in after.removed}
        for k, link in enumerate(after.added):
            last = k == len(after.added) - 1
            reach = self.reach_goal if last else self.reach
            for segment in reach(name, after, q, supports, support, parked, link, com_target):
                segments.append(segment)
                q = segment.nodes[-1]
            anchors[link] = self.frame_pose(q, link)
            supports[link] = anchors[link]
            support[link] = after.surfaces[link]
        if not after.added:
            segments.append(self.settle(name, after, q, supports))
        for link in after.removed:
            anchors.pop(link, None)
        return segments, anchors

    # -- release only ----------------------------------------------------------------------------
    def release(self, name, before, after, q, anchors, support) -> list[Segment]:
        """A transition that only releases contacts: shift, lift, ending exactly at q*_{i+1}.

        Planned backwards from q* (stable on Csup = Ci+1): with Csup held where q* has it and the
        CoM held at q*'s, each released link goes back to lift_m above where it rests, then down
        onto it.  That touching posture is the transition posture: the shift moves there with all
        of Ci held, and the lift is the backward path played forwards.
        """
        goal = after.q
        held = {l: self.frame_pose(goal, l) for l in after.contacts}
        released = {l: before.surfaces[l] for l in after.removed}
        resting = {l: anchors[l] for l in released}
        start = {l: self.frame_pose(goal, l) for l in released}
        rise = float(self.params["lift_m"])
        spec = PhaseSpec("lift", name, supports=held, touching={**support, **released}, moving=dict(start),
                         com_target=self.com(goal)[:2], posture=goal.copy())
        paths = {l: polyline([start[l].translation, resting[l].translation + rise * surface_normal(released[l]),
                              resting[l].translation], float(self.params["path_step_m"])) for l in released}
        n = max(len(path) for path in paths.values())

        def back_down(tasks, s):
            for link, path in paths.items():
                index = min(max(int(round(s * len(path))) - 1, 0), len(path) - 1)
                turn = pin.log3(start[link].rotation.T @ resting[link].rotation)
                set_moving(tasks, link, pin.SE3(start[link].rotation @ pin.exp3(min(1.0, 2 * s) * turn), path[index]))
        lift_back, _ = self.tracker.track(spec, goal.copy(), n, back_down)
        touch = lift_back[-1]
        for link in released:
            error = float(np.linalg.norm(self.frame_pose(touch, link).translation - resting[link].translation))
            if error > float(self.params["place_tolerance_m"]):
                raise StageError(f"transition {name}, phase lift: from the stage posture {link} cannot be brought "
                                 f"back to where it rests ({1000 * error:.1f} mm short)", stage="transitions")
        result = self.stability(touch, support)
        required = float(self.params["shift_margin_n"])
        if not (result.feasible and result.margin_n >= required):
            raise StageError(f"transition {name}, phase shift: the transition posture is not statically stable on "
                             f"Csup {sorted(support)} with a margin of {required:g} N ({result.margin_n:.1f} N, "
                             f"{result.status})", stage="transitions")
        # shift forwards: all of Ci held, CoM and posture towards the touching posture
        com_start, com_end = self.com(q)[:2], self.com(touch)[:2]
        spec = PhaseSpec("shift", name, supports={l: anchors[l] for l in before.contacts},
                         touching=dict(before.surfaces), com_target=com_start.copy(), posture=touch.copy())
        n = max(int(np.ceil(np.linalg.norm(com_end - com_start) / float(self.params["com_step_m"]))), 1)

        def toward(tasks, s):
            tasks["com"].target[:2] = com_start + s * (com_end - com_start)
        shift, _ = self.tracker.track(spec, q, n, toward)
        shift.append(touch.copy())
        moving = ",".join(released)
        return [Segment("shift", after.stage, dict(before.surfaces), "", shift, name),
                Segment("lift", after.stage, dict(support), moving, lift_back[::-1], name,
                        ",".join(released.values()))]

    # -- shift ---------------------------------------------------------------------------------
    def shift_targets(self, q, goal_q, support: dict[str, str]) -> list[np.ndarray]:
        data = self.forward(q)
        points = np.array([c.position for c in self.world.stability_contacts(data, support)])
        centre = points[:, :2].mean(axis=0)
        start, goal = self.com(q)[:2], self.com(goal_q)[:2]
        inset = float(self.params["shift_inset_m"])
        targets = [inside_hull(points[:, :2], goal, inset), inside_hull(points[:, :2], start, inset)]
        for base in (goal, start):
            targets += [base + a * (centre - base) for a in self.params["shift_blends"]]
        unique = []
        for t in targets:
            if not any(np.linalg.norm(t - u) < 1e-4 for u in unique):
                unique.append(t)
        return unique

    def shift(self, name, before, after, q, anchors, support):
        required = float(self.params["shift_margin_n"])
        best = (-np.inf, "no static equilibrium", None)
        for target in self.shift_targets(q, after.q, support):
            start = self.com(q)[:2]
            distance = float(np.linalg.norm(target - start))
            if distance < 1e-4:
                nodes = [q.copy()]
            else:
                spec = PhaseSpec("shift", name, supports={l: anchors[l] for l in before.contacts},
                                 touching=dict(before.surfaces), com_target=start,
                                 posture=(q if after.added else after.q).copy())
                n = max(int(np.ceil(distance / float(self.params["com_step_m"]))), 1)

                def update(tasks, s, start=start, target=target):
                    tasks["com"].target[:2] = start + s * (target - start)
                nodes, _ = self.tracker.track(spec, q, n, update)
            result = self.stability(nodes[-1], support)
            margin = result.margin_n if result.feasible else -np.inf
            if margin > best[0]:
                best = (margin, result.status, nodes)
            if margin >= required and after.added:  # the first acceptable: closest to the goal's CoM
                break
        if best[0] >= required:
            nodes = best[2]
            segment = None if len(nodes) < 2 else Segment("shift", after.stage, dict(before.surfaces), "", nodes, name)
            return nodes[-1], self.com(nodes[-1])[:2], segment
        raise StageError(f"transition {name}, phase shift: no transition posture is statically stable on "
                         f"Csup {sorted(support)} with a margin of {required:g} N (best of the CoM targets "
                         f"tried: {best[1]}" + (f", {best[0]:.1f} N)" if np.isfinite(best[0]) else ")"),
                         stage="transitions")

    # -- lift ----------------------------------------------------------------------------------
    def lift(self, name, after, q, supports, support, lifted, com_target) -> Segment:
        starts = {l: self.frame_pose(q, l) for l in lifted}
        rise = float(self.params["lift_m"])
        spec = PhaseSpec("lift", name, supports=supports, touching={**support, **lifted},
                         moving=starts, com_target=com_target, posture=q.copy())

        def update(tasks, s):
            for link, pose in starts.items():
                set_moving(tasks, link, pin.SE3(pose.rotation,
                                                pose.translation + s * rise * surface_normal(lifted[link])))
        n = max(int(np.ceil(rise / float(self.params["path_step_m"]))), 1)
        nodes, _ = self.tracker.track(spec, q, n, update)
        return Segment("lift", after.stage, dict(support), ",".join(lifted), nodes, name, ",".join(lifted.values()))

    # -- move and place --------------------------------------------------------------------------
    def waypoints(self, start: np.ndarray, target: np.ndarray, surface: str) -> tuple[list, np.ndarray]:
        """(rise, across) polyline corners from the start to the approach point, and the approach point."""
        normal = surface_normal(surface)
        approach = target + float(self.params["approach_m"]) * normal
        safe = max(start[2], approach[2])
        if surface == "obstacle_top" and start[0] < 0.0:  # crossing the near edge onto the top
            safe = max(safe, self.world.height + float(self.params["over_edge_m"]))
        up = np.array([start[0], start[1], safe])
        over = np.array([approach[0], approach[1], safe])
        return [start, up], [up, over, approach], approach

    def reach(self, name, after, q, supports, support, parked, link, com_target) -> list[Segment]:
        goal = self.frame_pose(after.q, link)
        surface = after.surfaces[link]
        start = self.frame_pose(q, link).translation
        rise, across, approach = self.waypoints(start, goal.translation, surface)
        step = float(self.params["path_step_m"])
        margin = float(self.params["clearance_m"])
        exclude = {self.world.touching_shape(l) for l in support}
        segments = []
        if self.limb_clearance(q, [link], exclude) < margin + 0.5 * float(self.params["clearance_buffer_m"]):
            if np.linalg.norm(rise[1] - rise[0]) < 1e-6:
                rise = [start, start + np.array([0.0, 0.0, float(self.params["lift_m"])])]
                across[0] = rise[1]
            segments.append(self.follow("lift", name, after, q, supports, support, parked, link, goal, rise,
                                        com_target, touching_link=False, margin=True))
            q = segments[-1].nodes[-1]
        else:
            across = [start] + across[1:] if np.linalg.norm(rise[1] - rise[0]) < 1e-6 else rise[:1] + across
        segments.append(self.follow("move", name, after, q, supports, support, parked, link, goal, across,
                                    com_target, touching_link=False, margin=True))
        q = segments[-1].nodes[-1]
        segments.append(self.follow("place", name, after, q, supports, support, parked, link, goal,
                                    [approach, goal.translation], com_target, touching_link=True, margin=False))
        reached = self.frame_pose(segments[-1].nodes[-1], link).translation
        error = float(np.linalg.norm(reached - goal.translation))
        if error > float(self.params["place_tolerance_m"]):
            raise StageError(f"transition {name}, phase place: {link} ends {1000 * error:.1f} mm from its "
                             f"target on {surface} (tolerance {1000 * float(self.params['place_tolerance_m']):g} mm)",
                             stage="transitions")
        return segments

    def reach_goal(self, name, after, q, supports, support, parked, link, com_target) -> list[Segment]:
        """Move, place and settle the last new contact so that the motion ends exactly at q*_{i+1}.

        Place and settle are planned backwards from q*: first the CoM goes from q*'s back to the
        transition CoM with every contact of Ci+1 held where q* has it (reversed: settle), then the
        link rises approach_m along its normal with the CoM held (reversed: place).  The forward
        move ends at that pre-place posture, so the contact is made exactly where q* makes it.
        """
        goal = after.q
        held = {l: self.frame_pose(goal, l) for l in after.contacts}
        surface = after.surfaces[link]
        settle_back = self.settle_backwards(name, link, goal, held, after, support, com_target)
        touch = settle_back[-1]
        # place, backwards: Csup held, CoM held, the link leaves its target along the normal
        touch_pose = self.frame_pose(touch, link)
        rise = float(self.params["approach_m"]) * surface_normal(surface)
        spec = PhaseSpec("place", name, supports={l: held[l] for l in support}, touching=dict(after.surfaces),
                         moving={link: touch_pose, **parked}, com_target=self.com(touch)[:2], posture=touch.copy())

        def away(tasks, s):
            set_moving(tasks, link, pin.SE3(touch_pose.rotation, touch_pose.translation + s * rise))
        n = max(int(np.ceil(float(self.params["approach_m"]) / float(self.params["path_step_m"]))), 1)
        place_back, _ = self.tracker.track(spec, touch.copy(), n, away)
        pre_place = place_back[-1]
        # lift (if needed) and move forwards, to the pre-place posture
        start = self.frame_pose(q, link).translation
        approach = self.frame_pose(pre_place, link)
        rise_path, across, _ = self.waypoints(start, approach.translation - rise, surface)
        across[-1] = approach.translation
        segments = []
        margin = float(self.params["clearance_m"])
        exclude = {self.world.touching_shape(l) for l in support}
        if self.limb_clearance(q, [link], exclude) < margin + 0.5 * float(self.params["clearance_buffer_m"]):
            if np.linalg.norm(rise_path[1] - rise_path[0]) < 1e-6:
                rise_path = [start, start + np.array([0.0, 0.0, float(self.params["lift_m"])])]
                across[0] = rise_path[1]
            segments.append(self.follow("lift", name, after, q, supports, support, parked, link, approach,
                                        rise_path, com_target, touching_link=False, margin=True))
            q = segments[-1].nodes[-1]
        elif np.linalg.norm(rise_path[1] - rise_path[0]) >= 1e-6:
            across = rise_path[:1] + across
        else:
            across = [start] + across[1:]
        move = self.follow("move", name, after, q, supports, support, parked, link, approach, across, com_target,
                           touching_link=False, margin=True, posture=pre_place)
        segments.append(move)
        # place: the body settles into the pre-place posture above the target, then the link goes down; two
        # timed pieces, so that the path's corner at the pre-place posture is passed at rest (a spline
        # through it would round it off, cutting into the distances the IK kept at the nodes)
        approach_nodes = self.converge(name, "place", move.nodes[-1], pre_place, supports, support)
        segments.append(Segment("place", after.stage, dict(support), link, [move.nodes[-1]] + approach_nodes,
                                name, surface))
        segments.append(Segment("place", after.stage, dict(support), link, place_back[::-1], name, surface))
        segments.append(Segment("settle", after.stage, dict(after.surfaces), "", settle_back[::-1], name))
        return segments

    def settle_backwards(self, name, link, goal, held, after, support, com_target) -> list[np.ndarray]:
        """From q*, all of Ci+1 held, the CoM back towards the transition CoM: the first of the fractions
        shift_blends (largest first) of the way whose posture is stable on Csup and keeps every held
        contact within half the drift tolerance."""
        start_com = self.com(goal)[:2]
        required = float(self.params["min_margin_n"])
        tolerance = 0.5 * float(self.params["support_drift_m"])
        best = (-np.inf, "no fraction tried")
        for fraction in sorted(self.params["shift_blends"], reverse=True):
            target = start_com + fraction * (com_target - start_com)
            spec = PhaseSpec("settle", name, supports=held, touching=dict(after.surfaces),
                             com_target=start_com.copy(), posture=goal.copy())
            n = max(int(np.ceil(np.linalg.norm(target - start_com) / float(self.params["com_step_m"]))), 1)

            def toward(tasks, s, target=target):
                tasks["com"].target[:2] = start_com + s * (target - start_com)
            nodes, _ = self.tracker.track(spec, goal.copy(), n, toward)
            drift = max(float(np.linalg.norm(self.frame_pose(node, l).translation - pose.translation))
                        for node in nodes for l, pose in held.items())
            result = self.stability(nodes[-1], support)
            margin = result.margin_n if result.feasible else -np.inf
            if drift <= tolerance and margin > required:
                return nodes
            best = max(best, (margin, f"{result.status}, contacts moved {1000 * drift:.1f} mm"), key=lambda b: b[0])
        raise StageError(f"transition {name}, phase settle: with {link} on its target the CoM cannot return over "
                         f"Csup {sorted(support)} with the contacts held (best margin {best[0]:.1f} N, {best[1]})",
                         stage="transitions")

    def follow(self, phase, name, after, q, supports, support, parked, link, goal, corners, com_target,
               touching_link: bool, margin: bool, posture=None) -> Segment:
        points = polyline([np.asarray(c, float) for c in corners], float(self.params["path_step_m"]))
        touching = dict(support)
        if touching_link:
            touching[link] = after.surfaces[link]
        start = self.frame_pose(q, link)
        turn = pin.log3(start.rotation.T @ goal.rotation)  # the orientation follows the path evenly
        moving = {link: start.copy(), **parked}
        spec = PhaseSpec(phase, name, supports=supports, touching=touching, moving=moving,
                         margin_links=(link,) if margin else (), com_target=com_target,
                         posture=after.q if posture is None else posture)

        def update(tasks, s):
            index = min(int(round(s * len(points))) - 1, len(points) - 1)
            set_moving(tasks, link, pin.SE3(start.rotation @ pin.exp3(s * turn), points[max(index, 0)]))
        nodes, _ = self.tracker.track(spec, q, len(points), update)
        return Segment(phase, after.stage, dict(support), link, nodes, name, after.surfaces[link])

    def converge(self, name, phase, q, target, supports, touching, margin_links=()) -> list[np.ndarray]:
        """Nodes from q to exactly ``target``: supports held, the horizontal CoM (level 2) and the posture
        (level 3) interpolated to the target's, so the CoM crosses the support region on a straight line."""
        com_start, com_end = self.com(q)[:2], self.com(target)[:2]
        spec = PhaseSpec(phase, name, supports=supports, touching=dict(touching), margin_links=margin_links,
                         com_target=com_start.copy(), posture=q.copy(), end=target)
        start = q.copy()
        largest = float(np.max(np.abs(pin.difference(self.model, start, target))))
        n = max(int(np.ceil(largest / float(self.params["posture_step_rad"]))), 1)

        def update(tasks, s):
            tasks["posture"].q_hint = pin.interpolate(self.model, start, target, s)
            tasks["com"].target[:2] = com_start + s * (com_end - com_start)
        nodes, _ = self.tracker.track(spec, q, n, update)
        gap = float(np.max(np.abs(pin.difference(self.model, nodes[-1], target))))
        if gap > float(self.params["converge_tolerance_rad"]):
            raise StageError(f"transition {name}, phase {phase}: the posture cannot be brought to the planned "
                             f"{'pre-place' if phase == 'place' else 'stage'} posture under the collision "
                             f"constraints ({gap:.3f} rad away)", stage="transitions")
        return nodes[1:] + [target.copy()]

    # -- settle ----------------------------------------------------------------------------------
    def settle(self, name, after, q, supports) -> Segment:
        spec = PhaseSpec("settle", name, supports=supports, touching=dict(after.surfaces), posture=q.copy())
        start = q.copy()
        largest = float(np.max(np.abs(pin.difference(self.model, start, after.q))))
        n = max(int(np.ceil(largest / float(self.params["posture_step_rad"]))), 1)

        def update(tasks, s):
            tasks["posture"].q_hint = pin.interpolate(self.model, start, after.q, s)
        nodes, _ = self.tracker.track(spec, q, n, update)
        nodes.append(after.q.copy())
        return Segment("settle", after.stage, dict(after.surfaces), "", nodes, name)
