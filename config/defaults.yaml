# mcplan default parameters, grouped by stage.  Every tunable number of a
# stage lives here with its unit and meaning.  Override with
# `--config FILE` (same layout, any subset) or `--set stage.key=value`.
# The effective parameters of a stage are part of its params digest.

model:
  friction: 0.5            # Coulomb friction coefficient, planner and MuJoCo alike (-)
  home_knee_flexion: 0.5   # standing posture: knee flexion, hips and ankles take -half each (rad)
  home_elbow_flexion: 0.3  # standing posture: elbow flexion, both arms (rad)
  home_shoulder_abduction: 0.1  # standing posture: arms away from the body, both sides (rad)
  servo_kp: 600.0          # MuJoCo position-servo stiffness, every joint (Nm/rad)
  servo_kd: 6.0            # MuJoCo position-servo damping, every joint (Nm s/rad)
  armature: 0.01           # rotor inertia added to every joint in MuJoCo (kg m^2)
  timestep: 0.002          # MuJoCo step (s)
  impratio: 10.0           # MuJoCo friction-to-normal impedance ratio, elliptic cones (a ratio of 1 lets contacts creep)
  noslip_iterations: 0     # MuJoCo's no-slip post-pass against creep in friction (iterations; 0 = off, 5 costs ~30 % speed)
  obstacle_size: [0.8, 1.2, 0.25]  # default MuJoCo obstacle: depth x, width y, height z (m)

ingest:
  max_abs_position_m: 1000.0       # m, a position beyond this in any axis is corrupt data (an error naming its frame)
  max_gap_fill_s: 0.1              # s, longest marker gap interpolated (flagged filled); longer gaps stay missing
  gap_fill_method: cubic           # cubic (spline through the valid samples) or linear
  clock_grid_s: 0.005              # s, resampling step of the speed signals correlated for the clock offset
  speed_smoothing_s: 0.05          # s, moving-average window applied to positions before taking speeds
  max_clock_offset_s: 10.0         # s, largest |OptiTrack start - Xsens start| searched
  clock_min_overlap: 0.5           # fraction of a marker's recording that must overlap Xsens at a tried offset (-)
  clock_candidates: 3              # correlation peaks tried in turn when the registration rejects the best one (-)
  clock_peak_separation_s: 0.2     # s, correlation peaks closer than this count as one
  min_marker_samples: 10           # valid samples a body marker needs to take part in clock and registration (-)
  refine_clock_offset: true        # refine the correlated clock offset jointly with the registration
  registration_dof: 4              # 4 = yaw + translation (both worlds gravity-aligned, Z-up), 6 = full rotation
  registration_samples: 400        # samples per body marker used by the registration fit (-)
  registration_rounds: 3           # rounds of (fit transform, re-pick each marker's Xsens segment by fit) (-)
  registration_alternations: 15    # per round, alternations of (marker offsets, transform) fits (-)
  registration_max_evaluations: 200  # residual evaluations of the final joint least-squares fit (-)
  registration_edge_margin_s: 0.06 # s, marker samples this close to the Xsens recording's ends are left out
  registration_loss_scale_m: 0.01  # m, scale of the robust (soft-L1) loss of the registration fit
  good_registration_rms_m: 0.005   # m, a residual this small ends the search over clock-offset peaks
  max_registration_rms_m: 0.05     # m, a registration residual above this is an error (wrong markers or clock)
  mcap_marker_radius_m: 0.012      # m, radius of the marker spheres drawn in ingest.mcap
  bvh_length_unit: auto            # BVH length unit: auto (from the skeleton's standing height), m, cm, mm or inch
  bvh_up_axis: auto                # BVH up axis: auto (the rest pose's pelvis-to-head direction), x, y or z

contacts:
  # --- transition rule (stages/contacts/priorities.py) ---
  # Reference link of a transition: the first support (link of Csup) in this order.
  # Feet first (a sole is a 6D contact), legs before arms, proximal before distal.
  reference_order: [RFoot, LFoot, RKnee, LKnee, RElbow, LElbow, RHand, LHand]
  # Chains, precedence and soft weights come from models/coman/contacts.yaml.
  # --- contact points (stages/contacts/tracks.py) ---
  # Per link: the Xsens segment it belongs to, its candidate contact points, and the
  # OptiTrack skin markers on it.  A candidate is either a point fixed in the segment's
  # frame (x forward, y left, z up in the identity pose; in units of body height) or
  # {along: next segment, at: fraction of the bone from this joint to the next,
  # radius_m: skin below the bone}: placed by the recording's own bone, whatever the
  # person's proportions.  Each sample the lowest candidate is the link's contact point
  # (a straight bone's lowest point is one of its ends).  The same points serve real
  # skeletons (BVH / MVNX of real people) and the synthetic samples, whose body model's
  # skin lies where these points are.
  # The knee is the front of the shin: real knee joint centres sit 10-16 cm above the
  # floor when kneeling (the shin slopes, or the person is thick-skinned), so a point a
  # fixed body-height offset from the knee centre is wrong for most people; the shin's
  # upper third (at <= 0.35) and not further, or a standing ankle would count as a knee
  # on the floor.  The forearm likewise stops at 0.35 of the elbow->wrist bone, or a hand
  # flat on the floor would be an elbow contact.  The hand is the lowest of palm,
  # knuckles (a fist) and wrist (SFU crawl: the wrist touches), the foot of heel and ball.
  # `point` (fixed in the segment, body heights) is where a stage's contact point is read:
  # on a flat hand palm, knuckles and wrist all touch and the lowest flips by millimetres,
  # so the candidates say when a link touches and the point where (the palm, the sole under
  # the heel, the forearm below the elbow, the shin below the knee; only its position along
  # the surface counts, the contact point is projected onto it).
  # max_rest_offset_m per link overrides the global bound below (see there).
  link_points:
    LFoot:  {segment: LeftFoot, markers: [LHeel], max_rest_offset_m: null, point: [-0.020, 0.000, -0.039],
             candidates: {heel: [-0.020, 0.000, -0.039], ball: {along: LeftToe, at: 1.0, radius_m: 0.02}}}
    RFoot:  {segment: RightFoot, markers: [RHeel], max_rest_offset_m: null, point: [-0.020, 0.000, -0.039],
             candidates: {heel: [-0.020, 0.000, -0.039], ball: {along: RightToe, at: 1.0, radius_m: 0.02}}}
    LHand:  {segment: LeftHand, markers: [LHandBack], max_rest_offset_m: null, point: [0.000, 0.040, -0.006],
             candidates: {palm: [0.000, 0.040, -0.006], knuckles: [0.000, 0.060, -0.006],
                          wrist: {along: LeftHand, at: 0.0, radius_m: 0.02}}}
    RHand:  {segment: RightHand, markers: [RHandBack], max_rest_offset_m: null, point: [0.000, -0.040, -0.006],
             candidates: {palm: [0.000, -0.040, -0.006], knuckles: [0.000, -0.060, -0.006],
                          wrist: {along: RightHand, at: 0.0, radius_m: 0.02}}}
    LElbow: {segment: LeftForeArm, markers: [LOlecranon], max_rest_offset_m: null, point: [0.000, 0.015, -0.017],
             candidates: {elbow: [0.000, 0.015, -0.017], forearm: {along: LeftHand, at: 0.35, radius_m: 0.03}}}
    RElbow: {segment: RightForeArm, markers: [ROlecranon], max_rest_offset_m: null, point: [0.000, -0.015, -0.017],
             candidates: {elbow: [0.000, -0.015, -0.017], forearm: {along: RightHand, at: 0.35, radius_m: 0.03}}}
    LKnee:  {segment: LeftLowerLeg, markers: [LPatella], max_rest_offset_m: null, point: [0.027, 0.000, -0.017],
             candidates: {knee: {along: LeftFoot, at: 0.0, radius_m: 0.05},
                          shin: {along: LeftFoot, at: 0.35, radius_m: 0.05}}}
    RKnee:  {segment: RightLowerLeg, markers: [RPatella], max_rest_offset_m: null, point: [0.027, 0.000, -0.017],
             candidates: {knee: {along: RightFoot, at: 0.0, radius_m: 0.05},
                          shin: {along: RightFoot, at: 0.35, radius_m: 0.05}}}
  # A skin marker is taken to carry its link's candidates (each its own offset in the
  # segment, fitted with the Xsens world's shift) when it sits within this of a fixed
  # candidate, or of a bone candidate's skin (a patella marker is 6 cm from the knee
  # joint centre, 1 cm from the skin 5 cm in front of it) (m)
  max_marker_offset_m: 0.06
  bias_prior: 0.0001       # ridge on the Xsens-world shift against the skin offset in their joint fit (-)
  max_resample_gap_s: 0.05 # markers are interpolated onto the Xsens clock across at most this (s)
  # --- detection (stages/contacts/detect.py), on each link's contact point ---
  # Distances are to the surface less the link's rest height (below); speeds come from
  # positions averaged over smooth_window_s.  The "normal speed" is how fast the point
  # approaches or leaves its nearest surface, |d distance/dt| (never above its speed): a
  # landed hand or knee still slides (SFU crawl: a hand at 0.2 m/s, a knee at 0.3-0.37 m/s
  # on the floor) but no longer comes closer.
  enter_distance_m: 0.04   # a contact starts below this distance ... (m)
  enter_speed_mps: 0.25    # ... when the point is slower than this: placed, not swept past (m/s)
  exit_distance_m: 0.06    # a contact ends above this distance (hysteresis: real points settle over a few
                           # cm, an SFU knee 7.7 -> 5.4 cm in its first 0.4 s on the floor) ... (m)
  exit_speed_mps: 0.3      # ... or when its normal speed exceeds this: it lifts off (a shin that slid over the
                           # table's edge and rises again, at 0.4-0.5 m/s; rests stay below 0.1 m/s) (m/s)
  smooth_window_s: 0.1     # positions are averaged over this window before differentiating (s)
  # Touchdown / release: each contact's start (end) moves to where the link's normal speed
  # first (last) stays below settle_speed_mps for settle_hold_s, by at most
  # max_settle_shift_s: the gates fire while the link still arrives (a 4 cm gate at the
  # 0.13-0.2 m/s of a last approach is 0.2-0.45 s early).  0.1 m/s lies between the normal
  # speeds of resting points (synthetic: < 0.03; SFU knees: 0.02-0.08) and those of the
  # last approach and first lift (synthetic 0.2 m/s; SFU 0.1-0.17 m/s while a knee starts
  # to rise).  The link's normal speed is the fastest of its lowest point and of every other
  # candidate within touch_band_m of the surface (less the rest height): a foot that rolls off
  # heel first is released when the heel rises, though the ball, its lowest point, leaves
  # 0.1-0.15 s later; a short slow spell of the ball in between is no rest (settle_hold_s).
  settle_speed_mps: 0.1    # (m/s)
  settle_hold_s: 0.1       # (s)
  max_settle_shift_s: 0.5  # (s)
  touch_band_m: 0.02       # (m)
  min_duration_s: 0.15     # releases shorter than this are discarded (s)
  min_contact_s: 0.15      # contacts shorter than this are discarded (s)
  # Largest height of a tracked point above a surface its link rests on, per rest (m): a
  # foot's model point rests 2-4.4 cm up in different stances of one take; an SFU wrist
  # 1.9-3.3 cm, an SFU forearm 1.2-2.8 cm; 4 cm keeps a hand hovering 5 cm over a hold, or
  # a knee 5 cm in front of the table, from counting as a rest
  # (link_points.<link>.max_rest_offset_m overrides it per link).
  max_rest_offset_m: 0.04
  rest_quantile: 0.25      # quantile of the resting distances taken as that height (-)
  # A rest: a spell of at least min_contact_s slower than this within the bound above.  A
  # contact during which its link never rests is no contact (a swinging foot brushing past
  # the table's front, a shin sliding over its edge at 0.14-0.16 m/s on its way up; SFU
  # rests are slower than 0.12 m/s in some 0.15 s of each) (m/s)
  rest_speed_mps: 0.12
  # --- segmentation ---
  merge_interval_s: 0.1    # contact-set changes closer than this form one transition (s)
  point_margin_s: 0.1      # contact points average a stage without its first and last this long (s)
  # --- sanity of the sequence (stages/contacts/sanity.py) ---
  # A climbing person is never airborne: a stage without any contact longer than this is a
  # missed contact (InputError naming the span) unless tags.csv covers it.  0.5 s is longer
  # than any hand-over-hand swap or hop onto a box (a jump's flight lasts 0.3-0.4 s).
  max_no_contact_s: 0.5
  short_stage_s: 0.2       # inner contact stages shorter than this are listed in the summary (s)
  flicker_gap_s: 0.3       # a link released and back within this is listed as a flicker (s)
  # --- contacts.mcap ---
  mcap_rate_hz: 30.0       # contact-point spheres are written at this rate (Hz)
  mcap_sphere_radius_m: 0.03  # radius of a contact-point sphere (m)

retarget:
  max_joint_speed_rps: 4.0        # velocity limit applied to the retargeted joints (rad/s; COMAN's URDF limit is 4)
  twist_from_hinge_deg: [10.0, 25.0]  # limb twist (ShYaw, HipYaw): taken from the segment rotation below the first
                                  # elbow/knee bend (deg), from the forearm/shin plane above the second, blended between
  limb_bone_passes: 1             # arms: passes alternating sag/lat and twist, as COMAN's upper arm leans 4.8° off
                                  # its twist axis (each pass shrinks the bone error about 10x: 3.3° -> 0.3°) (-)
  limb_fit_weights: [1.0, 1.0]    # where a limb's exact angles leave COMAN's limits: weights of the proximal and
                                  # distal segment direction errors in the refit within limits (-)
  limb_fit_iterations: 4          # Gauss-Newton iterations of that refit (converged by then on the real MVNX) (-)
  limb_fit_tolerance_deg: 2.0     # ... done only where clamping each angle turns a segment further than this (deg)
  hint_window_fraction: 0.3       # posture hint = mean posture over this middle fraction of each stage (-)
  human_hip_height_ratio: 0.52    # the demonstrator's hip-joint height / body height, for the body-size ratio (-)
  edge_margin_m: 0.03             # contact references kept this far inside the robot obstacle face they touch (m)
  floor_gap_m: 0.12               # a floor contact reference stays at least this far in front of the near face (m)
  mcap_rate_hz: 30.0              # frame rate of retarget.mcap (Hz; 0 = every frame)

postures:
  ik:                              # hierarchical differential IK (stages/ik)
    dt: 0.05                       # s, integration step: q <- q (+) v dt
    task_gain: 0.5                 # fraction of a contact task's error removed per step (-)
    posture_gain: 0.1              # fraction of the posture-hint error removed per step (-)
    damping: 1.0e-6                # Tikhonov weight on |v|^2 in every level's QP (1/s^2, task-row units)
    base_velocity_limit: 2.0       # free-flyer speed bound per axis (m/s, rad/s)
    max_iterations: 300            # iteration cap of one IK solve (-)
    step_tolerance: 1.0e-5         # rad: stop when the largest joint step |v dt| falls below this
    backend: daqp                  # QP backend: daqp (fast) or clarabel (reference)
  collision:                       # velocity dampers  n.(J1 - J2) v >= -gain (d - safety)/dt  for d < influence
    self_influence_distance: 0.05  # delta_i for self-collision pairs (m)
    self_safety_distance: 0.01     # delta_s for self-collision pairs (m)
    self_gain: 0.5                 # epsilon for self-collision pairs (-)
    obstacle_influence_distance: 0.05  # delta_i between robot shapes and the obstacle / floor (m)
    obstacle_safety_distance: 0.01     # delta_s between non-contact shapes and the obstacle / floor (m)
    obstacle_gain: 0.5             # epsilon for obstacle pairs (-)
    contact_penetration: 0.005     # m, how deep a contact link's touching shape may sink into its surface
    contact_gain: 0.5              # epsilon of the non-penetration rows of a touching shape (-)
  tolerances:
    support_m: 0.001               # a held support contact may move at most this (m)
    new_contact_m: 0.005           # a new contact must end this close to its target (m)
  stability:                       # static equilibrium, margin and torque check (stages/stability)
    cone_edges: 4                  # edges of the inscribed linearised friction pyramid per contact point (-)
    directions: 8                  # horizontal directions of the disturbance / CoM-shift margins (-)
    margin_cap_n: 1000.0           # N, the disturbance margin is reported up to this (an LP bound)
    com_margin_cap_m: 1.0          # m, the CoM-shift margin is reported up to this
    solver_tolerance: 1.0e-8       # Clarabel feasibility / gap tolerance (-)
    backend: daqp                  # LP solver: daqp (block by block, fast) or clarabel (one LP, reference)
    com_margin: true               # also compute the CoM margin (daqp: 8 more small LPs per evaluation)
  # --- the postures stage itself (stages/postures): stage_* solve rules, placement_* contact placement ---
  stage_max_iterations: 300        # IK iterations per stage solve at most (-)
  stage_step_tolerance: 1.0e-3     # rad: a solve stops once the joint step |v dt| is below this and the contacts are reached
  stage_max_step: 0.02             # rad or m: longest move of any coordinate in one IK iteration (trust region)
  stage_approach_height_m: 0.06    # m, a new contact first goes to a point this far off its surface (along the normal)
  stage_com_weight: 10.0           # weight of the level-3 CoM-over-contacts task beside the posture task (1/m^2 vs 1/rad^2)
  stage_release_weight: 100.0      # weight of the level-2 task lifting a just released link off its surface (1/m^2;
                                   # above stage_com_weight: the lift wins when the CoM task joins level 2)
  stage_release_lift_m: 0.04       # m, how far that task lifts it, straight along the surface normal (a sole stays level)
  stage_orientation_tolerance_rad: 0.01  # rad, a held sole may turn at most this
  stage_clearance_slack_m: 0.001   # m, distances may fall this short of delta_s (and contacts sink this deeper) at convergence
  stage_adjacent_safety_distance_m: 0.002  # m, delta_s of shapes on a touching shape's body or its parent (upper arm over a table elbow)
  stage_release_margin_n: 10.0     # N, a stage whose next transition releases a contact needs this margin on the supports it keeps
                                   # (transitions.shift_margin_n: the release's transition posture needs as much)
  stage_release_com_weight: 1000.0 # weight of the CoM task towards the kept supports beside the posture task (1/m^2 vs 1/rad^2)
  stage_release_inset_m: 0.03      # m, the first CoM target for that: the point this far inside the kept supports' hull nearest the CoM
  stage_release_com_blends: [0.5, 1.0]  # further CoM targets: fractions of the way from there to the kept supports' middle (-)
  # Knees: placed and held as a point; in the stages after the one that placed it, a level of its own under the new
  # contacts and above the posture keeps its shin's heading on the surface at the one it landed with (a shin lying
  # along the table cannot swivel about its knee point without sliding across it).  A preference: the new contacts,
  # or a CoM raised for equilibrium, still turn it (the samples: 24 deg at C7, 71 deg at C8); it changed C8's posture
  # (right shin landing diagonally, margin 79 -> 98 N), and with it the C7->C8 motion, so that both samples pass.
  held_pose_links: [LKnee, RKnee]
  placement_region_m: 0.05         # m, a contact target stays within this of its scaled reference
  placement_edge_margin_m: 0.03    # m, ... and this far inside the edges of its face
  placement_knee_edge_margin_m: 0.01  # m, a knee may land this close to an edge (shin over the near face)
  placement_step_m: 0.02           # m, first step of the pattern search
  placement_min_step_m: 0.005      # m, the search stops when its step falls below this
  placement_rounds: 3              # rounds of the pattern search per stage (-)
  placement_min_gain_n: 0.5        # N, a move is accepted only when it raises the stability margin by more than this
  placement_max_iterations: 60     # IK iterations of one warm-started placement trial (-)
  placement_foot_step_m: 0.02      # m, look-ahead: C0 feet move this much closer to the obstacle per retry
  placement_foot_max_advance_m: 0.12  # m, look-ahead: C0 feet move at most this far (the toe clearance below binds first)
  placement_foot_clearance_m: 0.03 # m, C0 toes stay at least this far in front of the near face
  mcap_force_scale_m_per_n: 0.002  # m/N, length of a contact-force arrow in postures.mcap
  contact_plan:                    # the robot's contact plan: edits of the demonstrated sequence (stages/postures/search.py)
    min_margin_n: 10.0             # N, every stage of an accepted plan resists at least this push (as stage_release_margin_n)
    transient_stage_s: 0.5         # s, a demonstrated stage shorter than this is transient: cheaper to drop
    max_candidates: 8              # plans rejected before the stage gives up (-)
    margin_weight_per_n: 0.01      # score = this x the plan's minimum margin - the cost of its edits (1/N)
    progress_weight: 1.5           # a candidate is tried in order of cost - this x the fraction of stages its parent held (-)
    costs:                         # cost of each departure from the demonstration (-)
      make_before_break: 1.0       # a release moved after the next placement
      keep_support: 1.5            # ... after the placement after next
      drop_transient_stage: 0.5    # a stage shorter than transient_stage_s left out
      drop_stage: 2.0              # any other stage left out
      add_support: 2.0             # a forearm put down beside its hand, kept to the end
      knee_on_edge: 1.0            # a knee placed on the near top edge (shin against the near face), not on the top

transitions:
  # --- phases (stages/transitions/phases.py); IK gains and dampers are the postures: section's ---
  hold_s: 2.0                      # s, every stage posture is held this long (validate judges the stage in its middle,
                                   # once the contacts made at its start have settled)
  clearance_m: 0.03                # m, the moving limb (its chain up to the hip or shoulder, and what hangs below it,
                                   # e.g. a knee's foot) keeps this far from obstacle and floor during "move"; one that
                                   # starts closer is pushed out to it while it first rises
  clearance_buffer_m: 0.008        # m, its dampers aim this much beyond clearance_m (discretisation headroom)
  free_clearance_m: 0.025          # m, a limb out of contact through a whole transition (a released foot while the
                                   # body shifts) keeps this far from obstacle and floor, or no closer than it starts
  damper_buffer_m: 0.0             # m, obstacle dampers aim this much beyond their safety distance (stage
                                   # postures may sit exactly at it: a buffer there would push the supports)
  self_buffer_m: 0.001             # m, self-collision dampers aim this much beyond delta_s (linearisation headroom;
                                   # with every far pair checked, a stage posture sits at delta_s against the waist
                                   # links and a wider buffer keeps the IK from converging into it)
  relax_headroom_m: 0.0005         # m, a damper never settles for less than this beyond what the checks demand
                                   # (a start posture closer is pushed out by it)
  lift_m: 0.05                     # m, a released link first rises this far along its surface normal
  approach_m: 0.06                 # m, a new contact is approached along its surface normal from this far
  over_edge_m: 0.08                # m, a link crossing onto the obstacle top passes this high above it
  path_step_m: 0.01                # m, spacing of the IK tracking nodes along a moving link's path
  com_step_m: 0.005                # m, spacing of the IK tracking nodes along the CoM path of a shift
  posture_step_rad: 0.02           # rad, spacing of the tracking nodes towards a stage posture (settle)
  node_iterations: 4               # IK iterations per tracking node (-)
  final_iterations: 150            # IK iterations to converge at the end of a phase (-)
  node_spacing_rad: 0.05           # rad, a node is kept whenever a joint has moved this far since the last one
  linearisation_tolerance_m: 0.001 # m, an IK step bringing a damped pair closer than its rows allow by more than
                                   # this is halved (the dampers are first order; a long step can cut a corner)
  step_halvings: 4                 # most halvings of one IK step (-)
  ik_damping: 1.0e-3               # Tikhonov weight of the tracking IK's levels (1/s^2): with less, a level whose
                                   # target is out of reach makes the step flip between its speed bounds every step
  support_gain: 1.0                # fraction of a held support's error removed per IK step (-)
  ik_joint_speed_rps: 1.0          # rad/s, joint velocity bound of the tracking IK (small steps keep supports exact)
  ik_base_speed: 0.5               # m/s and rad/s, free-flyer velocity bound of the tracking IK
  limit_margin_rad: 0.003          # rad, the tracking IK keeps joints this far inside their limits
  limit_gain: 0.2                  # fraction of its remaining range a joint may cover per IK step near a limit (-)
  rotation_weight: 0.3             # weight of a moving link's orientation (frame z axis; a sole's rotation rows) (-)
  posture_weight: 0.02             # weight of the posture task (lowest level) (-)
  converge_tolerance_rad: 0.02     # rad, largest joint gap left when the IK settles into a planned posture (else error)
  place_tolerance_m: 0.002         # m, a placed contact must end this close to its stage-posture position (the
                                   # postures stage holds supports within 1 mm of their targets: 2 mm between stages)
  # --- stability (stages/stability, the postures: stability section) ---
  min_margin_n: 1.0                # N, the stability margin on the active supports must exceed this at every sample
  shift_margin_n: 10.0             # N, margin the transition posture must have on Csup alone (at 3 N, table_climb's
                                   # C7->C8 lifted its right knee on 4 N, its shin kept off the arm, and tipped over)
  shift_inset_m: 0.05              # m, a shift CoM target on the Csup hull's edge is moved this far inside (3 cm: COMAN
                                   # tipped over its toes in physics while reaching for the table)
  shift_blends: [0.0, 0.25, 0.5, 0.75, 1.0]  # CoM targets tried for the shift: fractions from the goal posture's
                                   # (then the start posture's) CoM towards the centre of the Csup contacts (-)
  # --- checks of every output sample (stages/transitions/checks.py) ---
  support_drift_m: 0.002           # m, largest displacement of a held support contact from where it was made
  self_distance_tolerance_m: 0.0001  # m, a checked self-collision pair may dip this far below delta_s (the dampers hold a
                                   # pair sliding along delta_s to micrometres; the timing spline between nodes dips 10 um)
  contact_penetration_m: 0.006     # m, deepest an active contact's touching shape may sink into its surface
                                   # (the IK allows postures.collision.contact_penetration; 1 mm of discretisation)
  # --- time parameterisation (stages/transitions/timing.py) ---
  rate_hz: 100.0                   # Hz, sample rate of trajectory.parquet
  joint_speed_cap_rps: 1.0         # rad/s, quasi-static cap on every joint speed
  joint_acceleration_cap_rps2: 30.0  # rad/s^2, bound on every joint acceleration of the timing spline (-> phase length)
  com_acceleration_cap_mps2: 0.1    # m/s^2, bound on the horizontal CoM acceleration (centre of pressure within
                                   # CoM height / g x this of the CoM: 6 mm for COMAN)
  base_speed_cap_mps: 0.3          # m/s, cap on the floating base's linear speed (per axis)
  base_rotation_cap_rps: 0.5       # rad/s, cap on the floating base's angular speed (per axis)
  min_phase_s: 0.3                 # s, shortest phase (a phase with no motion is skipped)
  node_spacing_s: 0.005            # s at the speed caps, closest spacing of the path nodes the spline goes through
  # --- trajectory.mcap ---
  mcap_rate_hz: 25.0               # Hz, frame rate of trajectory.mcap

validate:
  # --- execution (stages/validate/simulate.py); servo gains and step are the model: section's ---
  settle_clearance_m: 0.001     # the first posture is lifted out of any penetration to this height above contact (m)
  settle_time_s: 1.0            # servos hold the first posture this long before the plan starts (s)
  final_hold_s: 2.0             # servos hold the last posture this long after the plan ends (s)
  # contact press (stages/validate/press.py): position control alone leaves some contacts of a multi-contact
  # posture unloaded; the servo targets of active hand/elbow/knee contacts are pressed into their surfaces
  press_force_n: 10.0           # normal force each pressed contact is regulated towards (N); 0 = plain position control
  press_gain_m_per_ns: 5.0e-4   # press depth rate per newton of force deficit (m/(N s)); servo stiffness ~5 N/mm
  press_min_m: 0.005            # every pressed contact's servo target sits at least this far into its surface (m)
  press_max_m: 0.02             # deepest press of a contact's servo target into its surface (m)
  press_release_mps: 0.02       # a contact leaving the plan's contact set lets go of its press this fast (m/s)
  press_rate_hz: 10.0           # rate at which the press and the distribution below read the contact forces and update their offsets (Hz)
  # internal-force distribution (stages/validate/distribute.py), at press_rate_hz: the servo targets move load between
  # the active contacts until each is inside a shrunk friction cone, the net force and moment kept
  distribute_gain_per_s: 6.0    # rate of the loop: fraction of the force change realised per second (1/s); 0 = off
  distribute_friction_ratio: 0.55  # each contact's friction is brought within this x mu x its normal force (-)
  distribute_min_force_n: 5.0   # ... and its normal force to at least this (N)
  distribute_max_offset_rad: 0.15  # largest servo-target offset of the loop per joint (rad)
  distribute_release_force_n: 15.0  # a contact the transition under way releases is unloaded to at most this (N) ...
  distribute_release_friction_ratio: 0.9  # ... with the others' friction within this x mu (-)
  distribute_release_hold_s: 0.5   # after a release the loop's offsets fade for this long (s)
  distribute_touchdown_hold_s: 1.0  # after a hand or elbow touches down the loop's offsets are held for this long (s)
  log_rate_hz: 100.0            # sample rate of sim.parquet and the criteria (Hz)
  mcap_rate_hz: 25.0            # sample rate of sim.mcap (Hz); JSON encoding is most of the stage's own time
  force_arrow_m_per_n: 0.002    # length of a contact-force arrow in sim.mcap per newton (m/N)
  # --- sim.mp4 (stages/validate/video.py; `--video` sets video: true) ---
  video: false                  # also render the run offscreen into sim.mp4 (EGL or OSMesa, H.264)
  video_fps: 25.0               # frames per second of sim.mp4; each frame is a sim.mcap sample (-> mcap_rate_hz)
  video_speed: 4.0              # sim.mp4 plays this many times faster than real time (-)
  video_size: [640, 480]        # width, height of sim.mp4 (pixels)
  video_force_arrow_m_per_n: 0.005  # length of a contact-force arrow in sim.mp4 per newton (m/N): longer than
                                    # sim.mcap's, so that a forearm's 10-20 N shows outside its capsule
  video_camera_distance_m: 1.8  # camera distance from the pelvis it follows (m)
  video_camera_azimuth_deg: 135.0   # camera azimuth about the vertical, MuJoCo's convention (deg)
  video_camera_elevation_deg: -20.0 # camera elevation, negative looks down (deg)
  # --- criteria (stages/validate/criteria.py); a value passes when <= its threshold unless noted ---
  base_position_tolerance_m: 0.10   # no fall: largest distance of the simulated base from the planned base (m)
  base_angle_tolerance_deg: 20.0    # no fall: largest rotation between simulated and planned base (deg)
  trunk_shapes: [Waist, DWL, DWS, DWYTorso]  # no fall: shapes of pelvis and torso (COMAN has no head shape)
  trunk_contact_force_n: 0.0        # no fall: largest force a trunk shape may take from floor or obstacle (N)
  contact_force_min_n: 1.0          # fidelity: a planned contact must push with at least this (N); slip: above it a contact "touches"
  contact_position_tolerance_m: 0.02  # fidelity: planned contact frame within this of its planned point (m)
  unplanned_force_max_n: 5.0        # fidelity: largest force on a shape of no planned contact link (N)
  fidelity_window_s: 0.1            # fidelity: forces and positions averaged over this window at mid-hold (s)
  final_floor_force_max_n: 0.0      # final hold: largest floor force on shapes without a planned floor contact (N)
  final_base_drift_m: 0.01          # final hold: largest base displacement during the final hold (m)
  max_penetration_m: 0.005          # deepest robot-environment penetration (m)
  support_slip_m: 0.01              # largest slide of a touching contact within one contact phase, a span of constant planned contact set (m)
  slip_regrasp_gap_s: 0.2           # slip: a contact not touching for longer than this is measured afresh when it touches again (s)
  slip_report_count: 5              # reported with the slip: the (contact, plan phase) pairs with the most slip within the phase (-)
  friction_limit_ratio: 0.95        # reported with the slip: time each planned contact spends with friction >= this x mu x normal force,
                                    # and its slip split into the part slid there and the part crept below it (-)
  tracking_error_mean_m: 0.03       # mean distance of the 8 contact frames from their planned positions (m)
  saturation_fraction_max: 0.05     # largest fraction of samples a joint's servo spends at its effort limit (-)
  saturation_ratio: 0.999           # a servo counts as saturated at |torque| >= this x effort limit (-)

synth:                              # `mcplan synth`: the synthetic demonstration generator (not a stage)
  duration_s: null                  # total length (s); null = the nominal phase lengths below (22.1 s)
  phase_s:                          # nominal phase lengths (s), all scaled together by duration_s
    lead_in: 1.5                    #   standing still before the first reach
    reach: 2.0                      #   moving a hand or elbow onto the table
    hold: 1.0                       #   staying still in a stage
    shift: 1.0                      #   shifting the weight before releasing a foot
    swing: 1.8                      #   foot off the floor until the knee lands on the table
    tail: 2.0                       #   staying still at the end
  rate_xsens_hz: 100.0              # MVNX frame rate (Hz)
  rate_optitrack_hz: 120.0          # Motive export frame rate (Hz)
  clock_offset_s: -0.8536           # OptiTrack start minus Xsens start (s); negative: OptiTrack started first
  optitrack_tail_s: 0.6             # OptiTrack keeps recording this long after the Xsens recording ends (s)
  motion_rate_hz: 100.0             # rate of the IK grid the true motion is interpolated from (Hz)
  touchdown_speed_mps: 0.2          # normal speed of a link in the last approach_s before touchdown (m/s)
  liftoff_speed_mps: 0.2            # normal speed of a released foot in its first approach_s (m/s)
  approach_s: 0.3                   # length of the straight approach / lift-off along the normal (s)
  path_clearance_m: 0.06            # a moving link's path passes this far above its landing height (m)
  clearance_m: 0.06                 # contact points and skin points (skeleton.skin_points) of links not in contact keep
                                    # this far from every surface (m): beyond the 4 cm a detector must accept as the
                                    # height of a resting point (real feet rest 2-4.4 cm up), with 2 cm to spare
  contact_tolerance_m: 0.002        # largest allowed IK error of a held contact (m)
  posture_weight: 0.05              # IK weight of the posture prior per joint angle (1/rad^2, relative)
  posture_stiff_factor: 10.0        # extra posture weight on clavicles, neck, elbow ab/adduction, wrist twist (-)
  trajectory_posture_gain: 1.0      # posture weight multiplier between keyframes (-)
  trajectory_pelvis_weight: 1.0     # IK weight of the blended keyframe pelvis pose between keyframes (1/m^2, 1/rad^2)
  max_joint_speed_radps: 4.0        # joint speed limit between IK grid instants (rad/s): no jumps
  max_pelvis_speed_mps: 1.0         # pelvis speed limit (m/s)
  max_pelvis_turn_radps: 2.0        # pelvis angular speed limit (rad/s)
  sway_amplitude_m: 0.006           # amplitude of the slow postural sway added to the pelvis reference (m)
  sway_frequency_hz: 0.25           # its main frequency (Hz); two slower/faster components ride on it
  path_weight: 100.0                # IK weight of a moving link's path (1/m^2, relative)
  keyframe_weights:                 # IK weights of the keyframe targets (relative)
    pelvis: 1.0                     #   pelvis position (1/m^2)
    pelvis_rotation: 0.1            #   pelvis tilt (1/rad^2)
    chest_rotation: 0.2             #   T8 tilt (1/rad^2)
    free_point: 1.0                 #   a link in the air (1/m^2)
  keyframe_iterations: 200          # IK iterations for a keyframe posture
  ik_iterations: 25                 # largest number of IK iterations per grid instant
  ik_contact_weight: 1.0e+6         # IK weight of held contacts (1/m^2, relative): far above all else
  ik_damping: 1.0e-4                # Tikhonov damping of the IK step (-)
  ik_tolerance_m: 1.0e-4            # IK stops when contacts are this close (m) ...
  ik_step_tolerance: 1.0e-3         # ... and the step is this small (norm of v, rad or m)
  ik_max_step: 0.03                 # largest change of one coordinate per IK iteration (rad or m)
  ik_max_task_step: 0.05            # largest contact correction per IK iteration (m)
  ik_activation_m: 0.03             # collision spheres closer than this to a surface get a constraint (m)
  marker_noise_mm: 1.0              # Gaussian noise of every OptiTrack coordinate, sigma (mm)
  short_gaps: 12                    # number of short occlusion gaps on skin markers
  short_gap_frames: [2, 20]         # length range of a short gap (OptiTrack frames)
  long_gap_s: 0.6                   # one long gap on the left olecranon marker while it is on the table (s)
  xsens_to_obstacle:                # nominal pose of the Xsens world in the obstacle frame (written to scene.yaml)
    translation: [-0.9, 0.1, 0.0]   #   m
    yaw_deg: 12.0                   #   deg
  xsens_error_m: 0.03               # the true translation differs from the nominal by up to this, per axis (m)
  xsens_error_deg: 1.5              # the true yaw differs from the nominal by up to this (deg)
  robot_obstacle_height_m: 0.25     # COMAN's obstacle height written to scene.yaml (m)

report:                             # `mcplan report` (also written at the end of `mcplan run`): its pictures (not a stage)
  image_size: [400, 300]            # width, height of a filmstrip picture (pixels)
  views:                            # the filmstrip's cameras, looking at the pelvis (MuJoCo's free camera: azimuth
                                    # 90 looks along +y, i.e. from COMAN's right; the obstacle's near face is x = 0)
    side: {azimuth_deg: 90.0, elevation_deg: -10.0, distance_m: 2.4}
    three_quarter: {azimuth_deg: 135.0, elevation_deg: -20.0, distance_m: 2.4}
  contact_point_radius_m: 0.025     # sphere drawn at a contact point, coloured by link (m)
  force_arrow_m_per_n: 0.003        # length of a contact-force arrow per newton (m/N)
  bone_radius_m: 0.025              # the demonstrator's stick figure: capsule radius (m, before scaling to COMAN)
  preview_frames: 40                # the animated preview of the simulated run (without --video): frames ...
  preview_fps: 10.0                 # ... played at this rate (a 4 s loop over the whole run)
  preview_size: [320, 240]          # width, height (pixels)
