"""The robot's contact plan: the demonstrated contact stages edited into stages COMAN can hold.

A plan is a tuple of RobotStage.  Each stage keeps where it came from (the
demonstrated stages it stands for, the one whose posture hint it uses) and
why it differs from the demonstration.  The edit operators are pure
functions from a plan to a new plan (or None when they do not apply); the
search (search.py) decides which to try, with the postures stage's own
solver as the judge.

    split_changes      a transition that changes several contacts becomes one stage per change,
                       the placements first (make before break)
    drop_stage         a stage is left out (merged into its neighbours), the changes into and out of it
                       split again; the last stage (the goal) is never dropped
    make_before_break  a release moves after the next placement: (-a, +b) becomes (+b, -a)
    keep_support       a release moves after the placement after next (a support held longer)
    add_support        a contact the demonstration did not use (an elbow whose hand is down, the forearm
                       staying on the surface) is placed before a stage and kept to the end
    set_mode           a contact touches in another mode from its placement on (a knee on the near top
                       edge, the shin against the near face, instead of the shin on the top)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import pandas as pd

from schemas import LINKS
from schemas.postures import CONTACT_MODES as DEFAULT_MODES
from schemas.postures import OTHER_CONTACT_MODES as OTHER_MODES

# Origins of a robot stage (schemas/postures.py CONTACT_PLAN).
DEMONSTRATED, MERGED, INSERTED, REORDERED = "demonstrated", "merged", "inserted", "reordered"
SUPPORTED, MODE_CHANGED = "supported", "mode_changed"
ORIGINS = (DEMONSTRATED, MERGED, INSERTED, REORDERED, SUPPORTED, MODE_CHANGED)

# An added support: the forearm of an arm whose hand is down (elbow beside its hand on one surface).
FOREARM_OF = {"LHand": "LElbow", "RHand": "RElbow"}


def ordered(links) -> tuple[str, ...]:
    links = set(links)
    return tuple(link for link in LINKS if link in links)


@dataclass(frozen=True)
class RobotStage:
    """One contact stage of the robot's plan."""

    contacts: tuple[str, ...]                # the contact set, in LINKS order
    surfaces: tuple[tuple[str, str], ...]    # (link, surface) for every contact
    hint_stage: int                          # the demonstrated stage whose posture hint it uses
    sources: tuple[int, ...]                 # the demonstrated stages it stands for
    origin: str = DEMONSTRATED
    reason: str = ""                         # why it differs from the demonstration ("" when it does not)
    t_start: float = 0.0                     # the demonstrated time span it stands for (s)
    t_end: float = 0.0
    modes: tuple[tuple[str, str], ...] = ()  # (link, mode) where a contact touches otherwise than DEFAULT_MODES

    def surface(self, link: str) -> str:
        return dict(self.surfaces)[link]

    def mode(self, link: str) -> str:
        return dict(self.modes).get(link, DEFAULT_MODES[link])

    def with_contacts(self, contacts, surfaces: dict[str, str], **changes) -> "RobotStage":
        contacts = ordered(contacts)
        modes = tuple((l, m) for l, m in changes.pop("modes", self.modes) if l in contacts)
        return replace(self, contacts=contacts, surfaces=tuple((l, surfaces[l]) for l in contacts), modes=modes,
                       **changes)


@dataclass(frozen=True)
class Edit:
    """One departure from the demonstrated sequence, with the reason that forced it."""

    operator: str
    stage: int          # the robot stage it concerns (in the plan it produced)
    links: tuple[str, ...]
    reason: str         # the binding constraint of the plan it repaired, with its number

    def line(self) -> str:
        return f"{self.operator} {','.join(self.links)} at C{self.stage}: {self.reason}"


def demonstrated_plan(contact_stages: pd.DataFrame) -> tuple[RobotStage, ...]:
    """The literal replay: one robot stage per demonstrated contact stage."""
    stages = []
    for _, row in contact_stages.sort_values("contact_stage").iterrows():
        k = int(row["contact_stage"])
        contacts = [str(c) for c in row["contacts"]]
        surfaces = dict(zip(contacts, (str(s) for s in row["surfaces"])))
        stages.append(RobotStage(ordered(contacts), tuple((l, surfaces[l]) for l in ordered(contacts)), k, (k,),
                                 t_start=float(row["t_start"]), t_end=float(row["t_end"])))
    return tuple(stages)


def change(before: RobotStage, after: RobotStage) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(added, removed) links of the transition before -> after."""
    return (ordered(set(after.contacts) - set(before.contacts)),
            ordered(set(before.contacts) - set(after.contacts)))


def _surfaces(*stages: RobotStage) -> dict[str, str]:
    out: dict[str, str] = {}
    for stage in stages:
        out.update(dict(stage.surfaces))
    return out


def split_changes(plan: tuple[RobotStage, ...], reason: str = "") -> tuple[RobotStage, ...]:
    """One contact changed per transition: a transition placing and releasing several contacts becomes
    a stage per placement (in LINKS order), then one per release.  The intermediate stages use the
    hint of the stage they lead to."""
    out = [plan[0]] if plan else []
    for after in plan[1:]:
        before = out[-1]
        added, removed = change(before, after)
        if len(added) + len(removed) > 1:
            surfaces = _surfaces(before, after)
            current = set(before.contacts)
            steps = [(link, True) for link in added] + [(link, False) for link in removed[:-1]]
            if not removed:
                steps = steps[:-1]
            why = reason or f"the demonstration changes {', '.join(('+' + l) for l in added)}" \
                            f"{' ' if added and removed else ''}{', '.join(('-' + l) for l in removed)} at once"
            for link, place in steps:
                current = current | {link} if place else current - {link}
                out.append(after.with_contacts(current, surfaces, origin=INSERTED, reason=why))
        out.append(after)
    return tuple(out)


def drop_stage(plan: tuple[RobotStage, ...], k: int, reason: str) -> tuple[RobotStage, ...] | None:
    """Leave stage k out (0 < k < last): its neighbours meet directly, the changes split again.  The
    stage after it records that it absorbed k."""
    if not 0 < k < len(plan) - 1:
        return None
    after = plan[k + 1]
    merged = replace(after, sources=tuple(sorted(set(after.sources) | set(plan[k].sources))),
                     origin=MERGED if after.origin == DEMONSTRATED else after.origin,
                     reason=reason, t_start=min(after.t_start, plan[k].t_start))
    return split_changes(plan[:k] + (merged,) + plan[k + 2:], reason)


def releases(plan: tuple[RobotStage, ...], k: int) -> str | None:
    """The link stage k releases when it changes exactly that one contact, else None."""
    if not 0 < k < len(plan):
        return None
    added, removed = change(plan[k - 1], plan[k])
    return removed[0] if not added and len(removed) == 1 else None


def delay_release(plan: tuple[RobotStage, ...], k: int, placements: int, reason: str
                  ) -> tuple[RobotStage, ...] | None:
    """Stage k releases link a; keep a through the next `placements` placements, releasing it right
    after the last of them.  None when k is no release, or fewer placements follow."""
    link = releases(plan, k)
    if link is None:
        return None
    seen, j = 0, k
    for j in range(k + 1, len(plan)):
        added, _removed = change(plan[j - 1], plan[j])
        if link in plan[j].contacts:
            return _hold_until_replaced(plan, k, j, link, reason)
        if added:
            seen += 1
            if seen == placements:
                break
    else:
        return None
    if j + 1 < len(plan) and link in plan[j + 1].contacts:
        return _hold_until_replaced(plan, k, j + 1, link, reason)   # it would be placed again right after
    surfaces = {**_surfaces(plan[k - 1]), **_surfaces(*plan[k:j + 1])}
    held = tuple(s.with_contacts(set(s.contacts) | {link}, surfaces, origin=REORDERED, reason=reason)
                 for s in plan[k + 1:j + 1])
    released = plan[j].with_contacts(plan[j].contacts, surfaces, origin=REORDERED, reason=reason,
                                     sources=plan[k].sources + plan[j].sources)
    return plan[:k] + held + (released,) + plan[j + 1:]


def _hold_until_replaced(plan, k: int, j: int, link: str, reason: str):
    """Link released at k and placed again at j: held throughout, the release and the re-placement
    both gone (the stage that re-placed it records that it stands for them)."""
    surfaces = {**_surfaces(*plan[k + 1:j]), link: plan[k - 1].surface(link)}
    held = [s.with_contacts(set(s.contacts) | {link}, surfaces, origin=REORDERED, reason=reason)
            for s in plan[k + 1:j]]
    if not held:
        return None
    held[-1] = replace(held[-1], sources=held[-1].sources + plan[k].sources + plan[j].sources)
    return plan[:k] + tuple(held) + plan[j + 1:]


def make_before_break(plan, k: int, reason: str):
    return delay_release(plan, k, 1, reason)


def keep_support(plan, k: int, reason: str):
    return delay_release(plan, k, 2, reason)


def add_support(plan: tuple[RobotStage, ...], k: int, link: str, surface: str, reason: str
                ) -> tuple[RobotStage, ...] | None:
    """Place `link` (on `surface`) in a stage inserted before stage k and keep it to the end; where the
    demonstration places it anyway that stage now changes nothing and is merged into the one before.
    None when k is C0, the link is in contact at k-1 or k, or the demonstration releases it later."""
    if not 0 < k < len(plan) or link in plan[k - 1].contacts or link in plan[k].contacts:
        return None
    later = [j for j in range(k, len(plan)) if link in plan[j].contacts]
    if later and any(link not in plan[j].contacts for j in range(later[0], len(plan))):
        return None
    out = list(plan[:k])
    out.append(plan[k - 1].with_contacts(set(plan[k - 1].contacts) | {link}, {**_surfaces(plan[k - 1]), link: surface},
                                         hint_stage=plan[k].hint_stage, sources=(), origin=INSERTED, reason=reason))
    for stage in plan[k:]:
        held = stage.with_contacts(set(stage.contacts) | {link}, {link: surface, **_surfaces(stage)},
                                   origin=SUPPORTED if stage.origin == DEMONSTRATED else stage.origin,
                                   reason=stage.reason or f"holds {link} (added before C{k})")
        if held.contacts == out[-1].contacts:
            out[-1] = replace(out[-1], sources=out[-1].sources + stage.sources)
        else:
            out.append(held)
    return tuple(out)


def set_mode(plan: tuple[RobotStage, ...], k: int, link: str, mode: str, reason: str
             ) -> tuple[RobotStage, ...] | None:
    """`link`, placed at stage k, touches in `mode` from there for as long as it stays down.  None when k
    does not place it, or it already touches so."""
    if not 0 < k < len(plan) or link not in plan[k].contacts or link in plan[k - 1].contacts \
            or plan[k].mode(link) == mode or mode not in OTHER_MODES.get(link, ()):
        return None
    out = list(plan)
    for j in range(k, len(plan)):
        if link not in plan[j].contacts:
            break
        stage = plan[j]
        out[j] = replace(stage, modes=tuple(sorted({**dict(stage.modes), link: mode}.items())),
                         origin=MODE_CHANGED if stage.origin == DEMONSTRATED else stage.origin,
                         reason=stage.reason or reason)
    return tuple(out)


def departures(plan: tuple[RobotStage, ...]) -> int:
    """Stages that are not a demonstrated stage unchanged."""
    return sum(1 for s in plan if s.origin != DEMONSTRATED)


def transient_stages(plan: tuple[RobotStage, ...], min_duration_s: float) -> list[int]:
    """Demonstrated stages shorter than `min_duration_s` (never C0 or the goal)."""
    return [k for k in range(1, len(plan) - 1)
            if plan[k].origin == DEMONSTRATED and plan[k].t_end - plan[k].t_start < min_duration_s]
