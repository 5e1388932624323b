# BVH skeletons -> the 23 Xsens MVN segments.  Read by stages/ingest/bvh.py.
#
# A segment takes the pose of the BVH joint whose frame carries the same bone:
# its origin is that joint's world position, its orientation that joint's world
# rotation (so the BVH rest pose, every channel zero, is Xsens's identity pose:
# standing, arms straight out to the sides — the T-pose BVH exporters use).
#
# A value is either
#   JointName                          the joint itself, or
#   {between: [Joint, Child], at: f}   the point a fraction f of the way from
#                                      Joint to its child Child: it rides rigidly
#                                      on Joint's bone, so it takes Joint's
#                                      orientation (used where a style has fewer
#                                      spine joints than Xsens's L5, L3, T12, T8).
#
# The style of a file is the one whose names all occur in it; when several fit,
# the one naming the most joints wins (a CMU file also fits the SFU names, a
# MotionBuilder file the SFU names too).  A namespace in front of every name
# ("Character1_Hips", "mixamorig:Hips") is allowed: it is whatever precedes the
# style's Pelvis joint name in the root's name.
version: 1

styles:
  # Xsens MVN's own BVH export (the names of MVN Studio's BVH writer): one joint
  # per Xsens segment, named after the joint at its proximal end.
  xsens_mvn:
    Pelvis: Hips
    L5: Chest
    L3: Chest2
    T12: Chest3
    T8: Chest4
    Neck: Neck
    Head: Head
    RightShoulder: RightCollar
    RightUpperArm: RightShoulder
    RightForeArm: RightElbow
    RightHand: RightWrist
    LeftShoulder: LeftCollar
    LeftUpperArm: LeftShoulder
    LeftForeArm: LeftElbow
    LeftHand: LeftWrist
    RightUpperLeg: RightHip
    RightLowerLeg: RightKnee
    RightFoot: RightAnkle
    RightToe: RightToe
    LeftUpperLeg: LeftHip
    LeftLowerLeg: LeftKnee
    LeftFoot: LeftAnkle
    LeftToe: LeftToe

  # BVH written with the Xsens segment names themselves.
  xsens_segments:
    Pelvis: Pelvis
    L5: L5
    L3: L3
    T12: T12
    T8: T8
    Neck: Neck
    Head: Head
    RightShoulder: RightShoulder
    RightUpperArm: RightUpperArm
    RightForeArm: RightForeArm
    RightHand: RightHand
    LeftShoulder: LeftShoulder
    LeftUpperArm: LeftUpperArm
    LeftForeArm: LeftForeArm
    LeftHand: LeftHand
    RightUpperLeg: RightUpperLeg
    RightLowerLeg: RightLowerLeg
    RightFoot: RightFoot
    RightToe: RightToe
    LeftUpperLeg: LeftUpperLeg
    LeftLowerLeg: LeftLowerLeg
    LeftFoot: LeftFoot
    LeftToe: LeftToe

  # CMU Graphics Lab database (the cgspeed BVH conversion): Hips -> LowerBack ->
  # Spine -> Spine1 -> Neck -> Neck1 -> Head; LHipJoint/RHipJoint sit between
  # Hips and the thighs with no rotation of their own that Xsens has.
  # Three spine joints for Xsens's four: L5 is the lower back, L3 the spine,
  # T12 halfway along the Spine bone (Spine's orientation), T8 the chest (Spine1,
  # where the shoulders attach).  Neck1 is part of Xsens's Neck.
  cmu:
    Pelvis: Hips
    L5: LowerBack
    L3: Spine
    T12: {between: [Spine, Spine1], at: 0.5}
    T8: Spine1
    Neck: Neck
    Head: Head
    RightShoulder: RightShoulder
    RightUpperArm: RightArm
    RightForeArm: RightForeArm
    RightHand: RightHand
    LeftShoulder: LeftShoulder
    LeftUpperArm: LeftArm
    LeftForeArm: LeftForeArm
    LeftHand: LeftHand
    RightUpperLeg: RightUpLeg
    RightLowerLeg: RightLeg
    RightFoot: RightFoot
    RightToe: RightToeBase
    LeftUpperLeg: LeftUpLeg
    LeftLowerLeg: LeftLeg
    LeftFoot: LeftFoot
    LeftToe: LeftToeBase

  # SFU Motion Capture Database (CMU names without LowerBack): Hips -> Spine ->
  # Spine1 -> Neck -> Head, the shoulders on Spine1.  Spine starts where Hips is
  # (1 mm above), so its bone is the whole lumbar and lower thoracic spine:
  # L5 is Spine, L3 and T12 sit a third and two thirds of the way up the Spine
  # bone (Spine's orientation), T8 is Spine1.
  sfu:
    Pelvis: Hips
    L5: Spine
    L3: {between: [Spine, Spine1], at: 0.333333}
    T12: {between: [Spine, Spine1], at: 0.666667}
    T8: Spine1
    Neck: Neck
    Head: Head
    RightShoulder: RightShoulder
    RightUpperArm: RightArm
    RightForeArm: RightForeArm
    RightHand: RightHand
    LeftShoulder: LeftShoulder
    LeftUpperArm: LeftArm
    LeftForeArm: LeftForeArm
    LeftHand: LeftHand
    RightUpperLeg: RightUpLeg
    RightLowerLeg: RightLeg
    RightFoot: RightFoot
    RightToe: RightToeBase
    LeftUpperLeg: LeftUpLeg
    LeftLowerLeg: LeftLeg
    LeftFoot: LeftFoot
    LeftToe: LeftToeBase

  # MotionBuilder (HumanIK characterisation names, also Mixamo's): Hips ->
  # Spine -> Spine1 -> Spine2 -> Neck -> Head, the shoulders on Spine2.
  # L5 is Spine, L3 Spine1, T12 halfway along the Spine1 bone (Spine1's
  # orientation), T8 Spine2.  Extra Spine3.. and Neck1.. joints, when present,
  # fold into T8 and Neck.
  motionbuilder:
    Pelvis: Hips
    L5: Spine
    L3: Spine1
    T12: {between: [Spine1, Spine2], at: 0.5}
    T8: Spine2
    Neck: Neck
    Head: Head
    RightShoulder: RightShoulder
    RightUpperArm: RightArm
    RightForeArm: RightForeArm
    RightHand: RightHand
    LeftShoulder: LeftShoulder
    LeftUpperArm: LeftArm
    LeftForeArm: LeftForeArm
    LeftHand: LeftHand
    RightUpperLeg: RightUpLeg
    RightLowerLeg: RightLeg
    RightFoot: RightFoot
    RightToe: RightToeBase
    LeftUpperLeg: LeftUpLeg
    LeftLowerLeg: LeftLeg
    LeftFoot: LeftFoot
    LeftToe: LeftToeBase
