# COMAN contact links, chains and self-collision pairs (read by models/robot.py).
#
# Shape names are the URDF <collision name=...>, equal to the link that holds
# the shape (LForearm is a fixed link on LElb; MuJoCo fuses it into LElb).
# Contact frames lie on the touching shape's outer surface with z along the
# inward normal; models/tools/make_coman_urdf.py derives them.

# Chain precedence, trunk first: a contact closer to the trunk takes
# precedence over one further out on the same chain (the `level` of a
# contact link names its place in its chain).
chains:
  left_arm: [shoulder, elbow, hand]
  right_arm: [shoulder, elbow, hand]
  left_leg: [hip, knee, foot]
  right_leg: [hip, knee, foot]

# weight: soft weight of the contact task inside its priority level (-).
contact_links:
  LFoot:  {frame: l_sole,  shape: LFoot,    chain: left_leg,  level: foot,  weight: 1.0}
  RFoot:  {frame: r_sole,  shape: RFoot,    chain: right_leg, level: foot,  weight: 1.0}
  LHand:  {frame: l_hand,  shape: LForearm, chain: left_arm,  level: hand,  weight: 0.1}
  RHand:  {frame: r_hand,  shape: RForearm, chain: right_arm, level: hand,  weight: 0.1}
  LElbow: {frame: l_elbow, shape: LElb,     chain: left_arm,  level: elbow, weight: 1.0}
  RElbow: {frame: r_elbow, shape: RElb,     chain: right_arm, level: elbow, weight: 1.0}
  LKnee:  {frame: l_knee,  shape: LLowLeg,  chain: left_leg,  level: knee,  weight: 1.0}
  RKnee:  {frame: r_knee,  shape: RLowLeg,  chain: right_leg, level: knee,  weight: 1.0}

# Contact links whose tasks are combined in one level when both are new.
symmetric_pairs:
  - [LFoot, RFoot]
  - [LHand, RHand]
  - [LElbow, RElbow]
  - [LKnee, RKnee]

# Self-collision (models/robot.py computes the checked pairs from the model):
# every pair of shapes more than `joints_apart_more_than` joints apart in the
# kinematic tree is checked, unless it is closer than `zero_posture_clearance_m`
# at the zero posture (q = 0: arms hanging, legs straight), where the capsule
# fits overlap or nearly touch by construction and a damper could never be
# satisfied.  "Joints apart" counts the moving joints on the tree path between
# the two shapes' bodies; a shape on a fixed link belongs to the body of the
# moving joint it hangs from (LForearm is on the LElbj body with LElb, as
# Pinocchio and MuJoCo merge them), so two shapes on one body are 0 apart,
# LShy-LForearm 1, DWYTorso-LElb 4 and Waist-LThighUpLeg 2.  Pairs within three
# joints (inside one limb, the trunk, a shoulder or a hip against the trunk)
# are never checked.  The checked pairs are the FCL velocity dampers of the
# planner and the only self-contacts MuJoCo computes (tests/test_model.py lists
# the counts).
self_collision:
  joints_apart_more_than: 3
  zero_posture_clearance_m: 0.01   # the planner's self-collision safety distance
  # The pairs the rule above excludes, documented: FCL signed distance at q = 0
  # in mm (negative = overlap).  The loader checks that this list is exactly
  # what the rule excludes; tests/test_model.py checks the distances.
  excluded_pairs:
    - {pair: [LThighUpLeg, LForearm], distance_at_zero_mm: -22, why: "the hanging forearm passes through the wide upper-thigh capsule"}
    - {pair: [RThighUpLeg, RForearm], distance_at_zero_mm: -22, why: "the hanging forearm passes through the wide upper-thigh capsule"}
    - {pair: [LHipMot, LForearm], distance_at_zero_mm: 2, why: "the hanging forearm grazes the hip motor capsule"}
    - {pair: [RHipMot, RForearm], distance_at_zero_mm: 2, why: "the hanging forearm grazes the hip motor capsule"}
    - {pair: [LThighUpLeg, RThighUpLeg], distance_at_zero_mm: 10, why: "the hip links' capsules nearly touch between the legs; the lower-thigh pair guards the legs crossing"}
