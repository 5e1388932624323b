"""Artifacts of the postures stage (data/processed/<demo>/robot_h<H>/postures/).

postures.parquet — one row per contact stage C0..Cn, in order (robot obstacle frame):
    contact_stage         int32   i of Ci (as in contacts/contact_stages.parquet)
    reference_link        string  the support the contact tasks are relative to (null: none)
    contacts, added       list<string>  the stage's contact set and its new contacts
    surfaces              list<string>  the surface of each contact (aligned with contacts; schemas.contacts.SURFACES)
    base_x .. base_qz     float64 floating base (Waist) pose: m, quaternion w,x,y,z (schemas.BASE_COLUMNS)
    <joint>               float64 rad, the 23 COMAN joints named as in the URDF
    target_<L>_x/y/z      float64 m, the contact target of link L (its contact frame's origin); NaN when L
                                  is not in the stage's contact set.  A support's target is exactly its
                                  target of the stage that placed it.
    achieved_<L>_x/y/z    float64 m, where L's contact frame ends (forward kinematics); NaN when not in contact
    reference_<L>_x/y/z   float64 m, the scaled demonstrated reference of a new contact (after the edge clamp or
                                  the rigid-link projection); NaN for supports and non-contacts
    force_<L>_x/y/z       float64 N, L's total contact force in the torque-optimal static equilibrium
    com_x, com_y, com_z   float64 m, centre of mass
    error_support_m       float64 m, largest distance of a support from its target
    error_new_m           float64 m, largest distance of a new contact from its target (0 when none)
    error_posture_rad     float64 rad, |q_joints - hint| (2-norm over the 23 joints)
    residual_level1/2/3   float64 the QP residual |A_k v - b_k| of each priority level at the last step (1/s units
                                  of the weighted task rows)
    stability_margin_n    float64 N, the push the posture resists in its weakest horizontal direction
    com_margin_m          float64 m, the CoM's distance to the edge of the static-equilibrium region
    torque_ratio          float64 -, the smallest achievable max |tau| / effort limit (<= 1)
    reference_margin_n    float64 N, the margin of the posture solved at the reference targets (NaN: not solvable)
    reference_com_margin_m float64 m, its CoM margin
    min_self_distance_m   float64 m, smallest distance of the checked self-collision pairs
    min_obstacle_distance_m float64 m, smallest distance of non-contact shapes to the floor and obstacle
    max_contact_penetration_m float64 m, deepest touching shape into its surface (>= 0)
    status                string  "solved" (a stage that cannot be solved fails the whole stage: no artifact)
    iterations            int32   IK iterations of the final solve
    solves                int32   IK solves spent on the stage (approach, placement trials, settling)
    placement_moves       int32   accepted moves of the contact placement
  Metadata: foot_advance_m (look-ahead shift of the C0 feet towards the obstacle), attempts.

contact_plan.parquet — the robot's contact plan: one row per robot contact stage C0..Cn (the stages
  of postures.parquet), with where it came from in the demonstrated sequence:
    contact_stage         int32   i of the robot's Ci
    contacts              list<string>  the contact set, in schemas.LINKS order
    surfaces              list<string>  the surface of each contact (aligned with contacts)
    modes                 list<string>  how each contact touches (aligned with contacts; CONTACT_MODES)
    origin                string  "demonstrated" (a demonstrated stage unchanged), "merged" (it absorbs a
                                  dropped stage), "inserted" (a stage the demonstration has not: one change of
                                  a split transition, or a placed support), "reordered" (a release moved after a
                                  placement), "supported" (a demonstrated stage holding an added support), "mode_changed" (a
                                  demonstrated stage with a contact in another mode)
    sources               list<int32>   the demonstrated contact stages (contacts/contact_stages.parquet) it
                                  stands for (empty for an inserted support stage)
    hint_stage            int32   the demonstrated stage whose posture hint it is solved towards
    reason                string  the binding constraint, with its number, that forced the departure ("" for
                                  an unchanged demonstrated stage)
  Metadata: demonstrated (the demonstrated contact sets, in order), edits (operator, stage, links,
  reason per edit), candidates (plans evaluated), cost, score.

postures.mcap — Foxglove JSON, one message per contact stage at log time = its index i (s):
    /postures/links     foxglove.FrameTransforms: every COMAN body frame in frame "obstacle"
    /postures/contacts  foxglove.SceneUpdate: the obstacle, targets (spheres), force arrows
"""

from __future__ import annotations

import pyarrow as pa

from schemas import BASE_COLUMNS, LINKS

POSTURES = "postures.parquet"
CONTACT_PLAN = "contact_plan.parquet"
MCAP = "postures.mcap"
TOPIC_LINKS = "/postures/links"
TOPIC_CONTACTS = "/postures/contacts"
WORLD_FRAME = "obstacle"

AXES = ("x", "y", "z")
LINK_GROUPS = ("target", "achieved", "reference", "force")
METRICS = ("com_x", "com_y", "com_z", "error_support_m", "error_new_m", "error_posture_rad",
           "residual_level1", "residual_level2", "residual_level3", "stability_margin_n", "com_margin_m",
           "torque_ratio", "reference_margin_n", "reference_com_margin_m", "min_self_distance_m",
           "min_obstacle_distance_m", "max_contact_penetration_m")
COUNTS = ("iterations", "solves", "placement_moves")


def link_column(group: str, link: str, axis: str) -> str:
    return f"{group}_{link}_{axis}"


def link_columns(group: str) -> list[str]:
    return [link_column(group, link, a) for link in LINKS for a in AXES]


def postures_schema(joints) -> pa.Schema:
    names = pa.list_(pa.string())
    fields = [("contact_stage", pa.int32()), ("reference_link", pa.string()), ("contacts", names), ("added", names),
              ("surfaces", names)]
    fields += [(c, pa.float64()) for c in BASE_COLUMNS]
    fields += [(j, pa.float64()) for j in joints]
    fields += [(c, pa.float64()) for g in LINK_GROUPS for c in link_columns(g)]
    fields += [(c, pa.float64()) for c in METRICS]
    fields += [("status", pa.string())]
    fields += [(c, pa.int32()) for c in COUNTS]
    return pa.schema(fields)


# How a contact touches (contact_plan.parquet's modes): each link's default, and the other modes an edit may
# choose: a knee on the near top edge with the shin against the near face instead of the shin on the top.
CONTACT_MODES = {"LFoot": "sole_flat", "RFoot": "sole_flat", "LHand": "palm", "RHand": "palm",
                 "LElbow": "forearm", "RElbow": "forearm", "LKnee": "shin_on_top", "RKnee": "shin_on_top"}
KNEE_ON_EDGE = "knee_on_edge"
OTHER_CONTACT_MODES = {"LKnee": (KNEE_ON_EDGE,), "RKnee": (KNEE_ON_EDGE,)}

_names = pa.list_(pa.string())
CONTACT_PLAN_SCHEMA = pa.schema([
    ("contact_stage", pa.int32()), ("contacts", _names), ("surfaces", _names), ("modes", _names),
    ("origin", pa.string()), ("sources", pa.list_(pa.int32())), ("hint_stage", pa.int32()), ("reason", pa.string()),
])
