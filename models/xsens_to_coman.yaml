# Xsens MVN (23 segments, 22 joints) -> COMAN (23 revolute joints).
# Applied by stages/retarget/mapping.py.
#
# Frames.
#   Xsens: in the `identity` pose of an MVNX file every segment frame is aligned
#   with the world (x forward, y left, z up): standing, arms straight out to the
#   sides, palms down (Xsens's T-pose), so an elbow flexes about its segment's z.
#   COMAN: every URDF joint origin has rpy 0, so at q = 0 all link frames are
#   aligned with the pelvis (Waist): standing, arms hanging down, elbow axes
#   lateral (y), legs straight.
#
# A chain takes the rotation of its Xsens child segment relative to its parent
# segment, R = R_parent^T R_child: this composes every Xsens joint between them
# (the four spine joints, the clavicle with the shoulder) into one rotation —
# rotations are composed, never Euler angles added.  `identity_pose` gives the
# COMAN joint angles that reproduce Xsens's identity pose of the chain; the
# rotation of COMAN's links at that pose re-expresses R in COMAN's frames (this
# is the zero-pose compensation: Xsens's arms-out zero against COMAN's
# arms-down zero).  R is then decomposed onto COMAN's joint axes read from the
# Pinocchio model (WaistLat's tilted axis included).
#
# Chain kinds:
#   rotation3  R = R_a1(q1) R_a2(q2) R_a3(q3) solved exactly (Davenport angles).
#   rotation2  the first two angles of the same decomposition (the ankles: COMAN
#              has no ankle yaw; the foot's twist about the shin is dropped).
#   limb       a 3-DOF proximal joint plus a 1-DOF hinge: sag and lat from the
#              rotation (they fix the proximal segment's direction), the hinge
#              angle from the distal segment's direction, and the yaw (twist about
#              the proximal segment) from the rotation when the hinge is nearly
#              straight and, when it is bent, as the twist that puts the distal
#              segment into COMAN's hinge plane (the human elbow has two degrees
#              of freedom where COMAN has one; this keeps both segment directions).
#              Where these angles leave COMAN's limits (a knee bent past 110°, a
#              hand on the chest needing more than 90° of ShYaw), the four angles
#              are refitted inside the limits to the two segment directions
#              (weighted least squares) instead of clamping each angle alone.
#
# A limb's `bones` name the COMAN joints/frames its proximal and distal bones run
# between (shoulder centre -> elbow -> wrist; hip -> knee -> ankle).  COMAN's
# elbow sits 15 mm in front of the upper arm's twist axis and its wrist 15 mm
# behind the elbow (bones 4.8° and 3.9° off the links' -z): the map turns the
# bones, not the link axes, onto the human segments, so a straight human arm
# gives RElbj = LElbj = -8.7°.
#
# Per joint: q = sign * angle + offset, angle from the decomposition about
# COMAN's own axis.  Because the decomposition uses COMAN's axes and the zero
# pose is compensated by `identity_pose`, every sign is +1 and every offset 0;
# they stay explicit so that a calibration can change one joint.
version: 1

dropped:
  segments: [Neck, Head, RightHand, LeftHand, RightToe, LeftToe]
  joints: [jT1C7, jC1Head, jRightWrist, jLeftWrist, jRightBallFoot, jLeftBallFoot]
  why: COMAN has no neck, head, wrist or toe joints.

chains:
  waist:
    kind: rotation3
    parent: Pelvis
    child: T8
    xsens_joints: [jL5S1, jL4L3, jL1T12, jT9T8]
    coman_joints: [WaistLat, WaistSag, WaistYaw]
    identity_pose_deg: {}
  right_arm:
    kind: limb
    parent: T8
    proximal: RightUpperArm
    distal: RightForeArm
    xsens_joints: [jRightT4Shoulder, jRightShoulder, jRightElbow]
    coman_joints: [RShSag, RShLat, RShYaw, RElbj]
    bones: {proximal: [RShLat, RElbj], distal: [RElbj, r_wrist]}
    identity_pose_deg: {RShLat: -90.0}
  left_arm:
    kind: limb
    parent: T8
    proximal: LeftUpperArm
    distal: LeftForeArm
    xsens_joints: [jLeftT4Shoulder, jLeftShoulder, jLeftElbow]
    coman_joints: [LShSag, LShLat, LShYaw, LElbj]
    bones: {proximal: [LShLat, LElbj], distal: [LElbj, l_wrist]}
    identity_pose_deg: {LShLat: 90.0}
  right_leg:
    kind: limb
    parent: Pelvis
    proximal: RightUpperLeg
    distal: RightLowerLeg
    xsens_joints: [jRightHip, jRightKnee]
    coman_joints: [RHipSag, RHipLat, RHipYaw, RKneeSag]
    bones: {proximal: [RHipLat, RKneeSag], distal: [RKneeSag, RAnkLat]}
    identity_pose_deg: {}
  left_leg:
    kind: limb
    parent: Pelvis
    proximal: LeftUpperLeg
    distal: LeftLowerLeg
    xsens_joints: [jLeftHip, jLeftKnee]
    coman_joints: [LHipSag, LHipLat, LHipYaw, LKneeSag]
    bones: {proximal: [LHipLat, LKneeSag], distal: [LKneeSag, LAnkLat]}
    identity_pose_deg: {}
  right_ankle:
    kind: rotation2
    parent: RightLowerLeg
    child: RightFoot
    xsens_joints: [jRightAnkle]
    coman_joints: [RAnkLat, RAnkSag]
    identity_pose_deg: {}
  left_ankle:
    kind: rotation2
    parent: LeftLowerLeg
    child: LeftFoot
    xsens_joints: [jLeftAnkle]
    coman_joints: [LAnkLat, LAnkSag]
    identity_pose_deg: {}

joints:
  WaistLat:  {chain: waist, sign: 1, offset: 0.0, why: "lateral trunk bend Pelvis->T8 about COMAN's tilted axis (0.94, 0, 0.34), first of the three waist angles"}
  WaistSag:  {chain: waist, sign: 1, offset: 0.0, why: "trunk flexion Pelvis->T8 about y (forward bend positive), the whole spine's flexion in one joint"}
  WaistYaw:  {chain: waist, sign: 1, offset: 0.0, why: "trunk axial rotation Pelvis->T8 about z, the remainder of the spine's rotation"}
  RShSag:    {chain: right_arm, sign: 1, offset: 0.0, why: "T8->RightUpperArm (clavicle included) flexion about y; arm forward is negative"}
  RShLat:    {chain: right_arm, sign: 1, offset: 0.0, why: "T8->RightUpperArm abduction about x; Xsens's arms-out zero is RShLat = -90 deg"}
  RShYaw:    {chain: right_arm, sign: 1, offset: 0.0, why: "humeral twist about the upper arm; chosen to put the forearm in the elbow plane when bent"}
  RElbj:     {chain: right_arm, sign: 1, offset: 0.0, why: "elbow flexion from the forearm direction in the upper arm's frame; flexion is negative"}
  LShSag:    {chain: left_arm, sign: 1, offset: 0.0, why: "T8->LeftUpperArm (clavicle included) flexion about y; arm forward is negative"}
  LShLat:    {chain: left_arm, sign: 1, offset: 0.0, why: "T8->LeftUpperArm abduction about x; Xsens's arms-out zero is LShLat = +90 deg"}
  LShYaw:    {chain: left_arm, sign: 1, offset: 0.0, why: "humeral twist about the upper arm; chosen to put the forearm in the elbow plane when bent"}
  LElbj:     {chain: left_arm, sign: 1, offset: 0.0, why: "elbow flexion from the forearm direction in the upper arm's frame; flexion is negative"}
  RHipSag:   {chain: right_leg, sign: 1, offset: 0.0, why: "Pelvis->RightUpperLeg flexion about y; thigh forward is negative"}
  RHipLat:   {chain: right_leg, sign: 1, offset: 0.0, why: "Pelvis->RightUpperLeg abduction about x; leg out to the right is negative"}
  RHipYaw:   {chain: right_leg, sign: 1, offset: 0.0, why: "thigh twist about z; chosen to put the shin in the knee plane when bent"}
  RKneeSag:  {chain: right_leg, sign: 1, offset: 0.0, why: "knee flexion from the shin direction in the thigh's frame; flexion is positive"}
  LHipSag:   {chain: left_leg, sign: 1, offset: 0.0, why: "Pelvis->LeftUpperLeg flexion about y; thigh forward is negative"}
  LHipLat:   {chain: left_leg, sign: 1, offset: 0.0, why: "Pelvis->LeftUpperLeg abduction about x; leg out to the left is positive"}
  LHipYaw:   {chain: left_leg, sign: 1, offset: 0.0, why: "thigh twist about z; chosen to put the shin in the knee plane when bent"}
  LKneeSag:  {chain: left_leg, sign: 1, offset: 0.0, why: "knee flexion from the shin direction in the thigh's frame; flexion is positive"}
  RAnkLat:   {chain: right_ankle, sign: 1, offset: 0.0, why: "RightLowerLeg->RightFoot inversion/eversion about x (first ankle axis)"}
  RAnkSag:   {chain: right_ankle, sign: 1, offset: 0.0, why: "RightLowerLeg->RightFoot dorsi/plantar flexion about y; the foot's twist is dropped"}
  LAnkLat:   {chain: left_ankle, sign: 1, offset: 0.0, why: "LeftLowerLeg->LeftFoot inversion/eversion about x (first ankle axis)"}
  LAnkSag:   {chain: left_ankle, sign: 1, offset: 0.0, why: "LeftLowerLeg->LeftFoot dorsi/plantar flexion about y; the foot's twist is dropped"}
