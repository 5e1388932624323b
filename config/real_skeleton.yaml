# Contact geometry and detection for real skeletons (BVH / MVNX exports of real people),
# used with --config config/real_skeleton.yaml.  The defaults fit the synthetic samples'
# body model; a real skeleton needs the contact points placed by its own bones and
# thresholds that tolerate its noise.
contacts:
  # Per link: candidate contact points, of which the lowest is the link's contact point each
  # sample.  A candidate is a point fixed in the segment's frame (body heights, as in
  # defaults.yaml) or {along: next segment, at: fraction of the bone from this joint to
  # the next, radius_m: skin below the bone}: placed by the recording's own bone,
  # whatever the person's proportions.  The knee is the front of the shin: real knee
  # joint centres sit 10-16 cm above the floor when kneeling, so a point a fixed
  # body-height offset from the knee centre is wrong for most people; only the shin's
  # upper third (at <= 0.35), or a standing ankle would count as a knee on the floor.
  # The forearm likewise stops at 0.35 of the elbow->wrist bone, or a hand flat on the
  # floor would be an elbow contact.  The knees' 5 cm skin radius takes up most of a knee
  # centre's height (SFU crawl: rests at -1.7 to +0.4 cm after it), so the global 4 cm bound
  # on rest heights holds; a suit whose knee centres sit higher needs a per-link
  # max_rest_offset_m (a wider bound makes a knee 5-10 cm in front of a table a rest).
  # The defaults keep one point per link: the synthetic samples' body model defines its
  # true contact points that way, and the tests hold the stage to them.
  link_points:
    LFoot:  {segment: LeftFoot, markers: [LHeel], candidates: {heel: [-0.020, 0.000, -0.039],
             ball: {along: LeftToe, at: 1.0, radius_m: 0.02}}}
    RFoot:  {segment: RightFoot, markers: [RHeel], candidates: {heel: [-0.020, 0.000, -0.039],
             ball: {along: RightToe, at: 1.0, radius_m: 0.02}}}
    LHand:  {segment: LeftHand, markers: [LHandBack], candidates: {palm: [0.000, 0.040, -0.006],
             knuckles: [0.000, 0.060, -0.006], wrist: {along: LeftHand, at: 0.0, radius_m: 0.02}}}
    RHand:  {segment: RightHand, markers: [RHandBack], candidates: {palm: [0.000, -0.040, -0.006],
             knuckles: [0.000, -0.060, -0.006], wrist: {along: RightHand, at: 0.0, radius_m: 0.02}}}
    LElbow: {segment: LeftForeArm, markers: [LOlecranon], candidates: {elbow: [0.000, 0.015, -0.017],
             forearm: {along: LeftHand, at: 0.35, radius_m: 0.03}}}
    RElbow: {segment: RightForeArm, markers: [ROlecranon], candidates: {elbow: [0.000, -0.015, -0.017],
             forearm: {along: RightHand, at: 0.35, radius_m: 0.03}}}
    LKnee:  {segment: LeftLowerLeg, markers: [LPatella],
             candidates: {knee: {along: LeftFoot, at: 0.0, radius_m: 0.05},
                          shin: {along: LeftFoot, at: 0.35, radius_m: 0.05}}}
    RKnee:  {segment: RightLowerLeg, markers: [RPatella],
             candidates: {knee: {along: RightFoot, at: 0.0, radius_m: 0.05},
                          shin: {along: RightFoot, at: 0.35, radius_m: 0.05}}}
  # Measured on the SFU crawl (tests/fixtures/README.md): a real point settles over a few
  # cm (a knee sinks 7.7 -> 5.4 cm in its first 0.4 s on the floor) and its speed from a
  # suit's joint centres is noisy to 0.1-0.2 m/s at rest, so the gates widen.
  enter_distance_m: 0.04
  exit_distance_m: 0.06
  enter_speed_mps: 0.25
  settle_speed_mps: 0.25
  settle_hold_s: 0.03
