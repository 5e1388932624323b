"""Contact preload: servo targets that press the planned point contacts into their surfaces.

A posture on several contacts is statically indeterminate: which contacts carry
the weight is decided by the servos' stiffness and millimetre-sized tracking
errors, and under position control a planned elbow or knee can end up resting
a millimetre above its surface with no load at all.  A position-controlled
humanoid presses its contacts on purpose: here the servo targets of every
active hand, elbow and knee contact are moved ``contact_preload_m`` into its
surface (along the surface normal) with the soles kept where they are, by the
least-norm joint offset of the actuated joints:

    n_c' J_c dq = -preload   for every active point contact c
    J_s dq = 0               for every active sole s (6 rows)

The offsets are evaluated every 1 / preload_rate_hz along the plan and
interpolated by simulate.py; the criteria still compare the simulated contacts
with the plan's own points.
"""

from __future__ import annotations

import fcl
import numpy as np
import pinocchio as pin

from schemas import LINKS
from stages.validate.plan import Plan


def planned_normals(plan: Plan, row: int) -> dict[str, np.ndarray]:
    """The outward surface normal of every link active at plan sample ``row`` (stage entered or the one before)."""
    stage = int(plan.stage[row])
    known = {c.link: c.normal for c in plan.contacts_of(stage - 1)}
    known.update({c.link: c.normal for c in plan.contacts_of(stage)})
    return {link: np.asarray(known[link], float) for link, on in zip(LINKS, plan.active[row])
            if on and link in known}


def preload_offsets(robot, plan: Plan, preload_m: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(times (K,), joint offsets (K, J) in plan.joint_names order)."""
    model = robot.model
    data = model.createData()
    columns = [model.joints[model.getJointId(name)].idx_v for name in plan.joint_names]
    times = np.arange(plan.time_s[0], plan.time_s[-1] + 1e-9, 1.0 / float(rate_hz))
    rows = np.clip(np.searchsorted(plan.time_s, times), 0, len(plan.time_s) - 1)
    offsets = np.zeros((len(times), len(columns)))
    for k, row in enumerate(rows):
        normals = planned_normals(plan, int(row))
        if not normals:
            continue
        q = plan.q_at(robot, float(plan.time_s[row]))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        A, b = [], []
        for link, normal in normals.items():
            contact = robot.contact_links[link]
            J = pin.getFrameJacobian(model, data, contact.frame_id, pin.LOCAL_WORLD_ALIGNED)[:, columns]
            if isinstance(robot.shape(contact.shape).geometry, fcl.Box):  # a sole stays where it is
                A.append(J)
                b.append(np.zeros(6))
            else:
                A.append(normal[None, :] @ J[:3])
                b.append([-float(preload_m)])
        if all(not np.any(row_b) for row_b in b):
            continue
        offsets[k] = np.linalg.lstsq(np.vstack(A), np.concatenate(b), rcond=1e-6)[0]
    return times, offsets
