"""Contact pressing: servo targets that press the planned point contacts until they carry load.

A posture on several contacts is statically indeterminate: which contacts carry
the weight is decided by the servos' stiffness and millimetre-sized geometric
differences.  The planner lets a touching capsule sink a few millimetres into
its surface where MuJoCo does not, so under plain position control a forearm
lying on the table rests on its elbow end and lifts the hand end off (a seesaw),
or a knee hovers a millimetre above its point.  A position-controlled humanoid
with joint torque sensing (COMAN has them) regulates the push of its contacts
instead; this module is that outer loop.

Every 1 / press_rate_hz, for each active hand, elbow and knee contact c, its
press depth d_c integrates the normal-force deficit it measured on its planned
surface,

    d_c <- clip(d_c + press_gain * (press_force_n - f_c) * dt, press_min_m, press_max_m),

(a new contact ramps into press_min_m at press_release_mps; without a minimum
press, contacts that carry much more than press_force_n back off to the bare
plan, and on the sample climb the base drifted 8 cm off the plan).  A contact
no longer in the plan's contact set lets go at press_release_mps, and the
servo targets move by the least-norm joint offset that presses every
contact d_c along its surface normal while the soles stay where they are:

    n_c' J_c dq = -d_c        for every pressed point contact c
    J_s dq = 0                for every active sole s (6 rows)

The offset changes linearly between updates (simulate.py).  The criteria still
compare the simulated contacts with the plan's own points.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from schemas import LINKS
from schemas.transitions import SURFACES
from stages.validate.plan_input import Plan


class ContactPress:
    """The press depths of the point contacts and the joint offsets that realise them."""

    def __init__(self, robot, plan: Plan, shape_names: list[str], params: dict):
        self.robot, self.plan = robot, plan
        self.data = robot.model.createData()
        self.columns = [robot.model.joints[robot.model.getJointId(name)].idx_v for name in plan.joint_names]
        self.force_n = float(params["press_force_n"])
        self.gain = float(params["press_gain_m_per_ns"])
        self.min_depth = float(params["press_min_m"])
        self.max_depth = float(params["press_max_m"])
        self.release = float(params["press_release_mps"])
        self.shape_of = {link: shape_names.index(c.shape) for link, c in robot.contact_links.items()}
        self.depth = {link: 0.0 for link in LINKS}
        self.normal = {link: np.zeros(3) for link in LINKS}

    def update(self, t: float, shape_force: np.ndarray, dt: float) -> np.ndarray:
        """New depths from the measured forces ``shape_force`` (S, F); the joint offsets (J,) at instant t."""
        active = self.plan.active_contacts_at(t)
        for link in LINKS:
            if self.robot.is_sole(link):
                continue
            if link in active:
                contact = active[link]
                force = float(shape_force[self.shape_of[link], SURFACES.index(contact.surface)])
                self.normal[link] = np.asarray(contact.normal, float)
                floor = min(self.min_depth, self.depth[link] + self.release * dt)  # ramps into the minimum
                self.depth[link] = float(np.clip(self.depth[link] + self.gain * (self.force_n - force) * dt,
                                                 floor, self.max_depth))
            else:
                self.depth[link] = max(0.0, self.depth[link] - self.release * dt)
        pressed = [link for link in LINKS if self.depth[link] > 0.0]
        if not pressed:
            return np.zeros(len(self.columns))
        soles = [link for link in active if self.robot.is_sole(link)]
        return self.offsets(self.plan.q_at(self.robot, t), {link: self.depth[link] for link in pressed}, soles)

    def offsets(self, q: np.ndarray, depths: dict[str, float], soles: list[str]) -> np.ndarray:
        """Least-norm joint offsets (J,) at q moving each link of ``depths`` that far along minus its
        normal, the ``soles`` held."""
        model, data = self.robot.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rows, targets = [], []
        for link in soles:
            rows.append(self._jacobian(link))
            targets.append(np.zeros(6))
        for link, depth in depths.items():
            rows.append(self.normal[link][None, :] @ self._jacobian(link)[:3])
            targets.append([-depth])
        return np.linalg.lstsq(np.vstack(rows), np.concatenate(targets), rcond=1e-6)[0]

    def _jacobian(self, link: str) -> np.ndarray:
        frame = self.robot.contact_links[link].frame_id
        return pin.getFrameJacobian(self.robot.model, self.data, frame, pin.LOCAL_WORLD_ALIGNED)[:, self.columns]
