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

# Shape pairs checked for self-collision (FCL velocity dampers in the
# planner; the same body pairs are the only self-contacts MuJoCo computes).
# Every pair is at least 15 mm apart at the zero posture and at the home
# posture, more than the planner's self-collision safety distance.
self_collision_pairs:
  # left against right (the thesis' set)
  - [LElb, RElb]
  - [LForearm, RForearm]
  - [LShy, RShy]
  - [LFoot, RFoot]
  - [LLowLeg, RLowLeg]
  - [LThighLowLeg, RThighLowLeg]
  - [LElb, RForearm]
  - [RElb, LForearm]
  - [LFootmot, RFootmot]
  - [LFoot, RFootmot]
  - [RFoot, LFootmot]
  - [LLowLeg, RFoot]
  - [RLowLeg, LFoot]
  - [LThighLowLeg, RLowLeg]
  - [RThighLowLeg, LLowLeg]
  # elbows against knees (the thesis' set)
  - [LElb, LLowLeg]
  - [LElb, RLowLeg]
  - [RElb, LLowLeg]
  - [RElb, RLowLeg]
  # arms against legs (hands and elbows near the thighs, shins and feet when crouching)
  - [LElb, LThighLowLeg]
  - [RElb, RThighLowLeg]
  - [LForearm, LThighLowLeg]
  - [RForearm, RThighLowLeg]
  - [LForearm, LLowLeg]
  - [RForearm, RLowLeg]
  - [LForearm, RLowLeg]
  - [RForearm, LLowLeg]
  - [LForearm, LFoot]
  - [RForearm, RFoot]
  # forearms and elbows against the trunk
  - [LForearm, Waist]
  - [RForearm, Waist]
  - [LForearm, DWYTorso]
  - [RForearm, DWYTorso]
  - [LElb, DWYTorso]
  - [RElb, DWYTorso]
  # knees against the chest (deep crouch)
  - [LThighLowLeg, DWYTorso]
  - [RThighLowLeg, DWYTorso]
  - [LLowLeg, DWYTorso]
  - [RLowLeg, DWYTorso]

# Every pair not listed above is unchecked: pairs inside one chain or inside
# the trunk move (nearly) rigidly together, and the pairs below are closer
# than the safety distance at the zero posture by construction of the capsule
# fits (signed distance at q = 0 in mm, negative = overlap, measured with FCL;
# tests/test_model.py asserts these numbers), so a damper on them could never
# be satisfied.
excluded_pairs:
  - {pair: [Waist, LHipMot], distance_at_zero_mm: -53, why: "hip motor capsule sits inside the pelvis capsule"}
  - {pair: [Waist, RHipMot], distance_at_zero_mm: -53, why: "hip motor capsule sits inside the pelvis capsule"}
  - {pair: [Waist, LThighUpLeg], distance_at_zero_mm: -65, why: "upper thigh capsule reaches into the pelvis capsule"}
  - {pair: [Waist, RThighUpLeg], distance_at_zero_mm: -65, why: "upper thigh capsule reaches into the pelvis capsule"}
  - {pair: [DWYTorso, LShp], distance_at_zero_mm: -75, why: "shoulder pitch capsule is inside the chest capsule"}
  - {pair: [DWYTorso, RShp], distance_at_zero_mm: -75, why: "shoulder pitch capsule is inside the chest capsule"}
  - {pair: [DWYTorso, LShr], distance_at_zero_mm: -25, why: "shoulder roll capsule overlaps the chest capsule"}
  - {pair: [DWYTorso, RShr], distance_at_zero_mm: -25, why: "shoulder roll capsule overlaps the chest capsule"}
  - {pair: [DWYTorso, LShy], distance_at_zero_mm: -22, why: "upper arm capsule overlaps the chest capsule with the arm down"}
  - {pair: [DWYTorso, RShy], distance_at_zero_mm: -24, why: "upper arm capsule overlaps the chest capsule with the arm down"}
  - {pair: [LThighUpLeg, LForearm], distance_at_zero_mm: -22, why: "the hanging forearm passes through the wide upper-thigh capsule"}
  - {pair: [RThighUpLeg, RForearm], distance_at_zero_mm: -22, why: "the hanging forearm passes through the wide upper-thigh capsule"}
  - {pair: [LThighUpLeg, RThighUpLeg], distance_at_zero_mm: 10, why: "the hip links' capsules nearly touch between the legs; the lower-thigh pair guards the legs crossing"}
