"""Where the floating base and the joints sit in a free-flyer model's configuration q and velocity v.

Pinocchio orders q as (base position, base quaternion x, y, z, w, joint coordinates) and v as (base linear,
base angular, joint velocities).  The base's sizes are those of Pinocchio's free-flyer joint and the joints'
come from the model, so generic code never writes a robot's dimensions.
"""

from __future__ import annotations

import pinocchio as pin

BASE_NQ = pin.JointModelFreeFlyer().nq  # position (3) and quaternion (4)
BASE_NV = pin.JointModelFreeFlyer().nv  # linear and angular velocity (3 + 3)


def joint_q_slice(model: pin.Model) -> slice:
    """The joint coordinates within q (everything after the floating base)."""
    return slice(BASE_NQ, model.nq)


def joint_v_slice(model: pin.Model) -> slice:
    """The joint velocities within v."""
    return slice(BASE_NV, model.nv)
