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
  obstacle_size: [0.8, 1.2, 0.25]  # default MuJoCo obstacle: depth x, width y, height z (m)

ingest:
  max_gap_fill_s: 0.1              # s, longest marker gap interpolated (flagged filled); longer gaps stay missing
  gap_fill_method: cubic           # cubic (spline through the valid samples) or linear
  clock_grid_s: 0.005              # s, resampling step of the speed signals correlated for the clock offset
  speed_smoothing_s: 0.05          # s, moving-average window applied to positions before taking speeds
  max_clock_offset_s: 10.0         # s, largest |OptiTrack start - Xsens start| searched
  refine_clock_offset: true        # refine the correlated clock offset jointly with the registration
  registration_dof: 4              # 4 = yaw + translation (both worlds gravity-aligned, Z-up), 6 = full rotation
  registration_samples: 400        # samples per body marker used by the registration fit (-)
  registration_candidates: 3       # Xsens segments tried per body marker, best speed correlation first (-)
  registration_loss_scale_m: 0.01  # m, scale of the robust (soft-L1) loss of the registration fit
  max_registration_rms_m: 0.05     # m, a registration residual above this is an error (wrong markers or clock)
  mcap_marker_radius_m: 0.012      # m, radius of the marker spheres drawn in ingest.mcap

contacts:
  # --- transition rule (stages/contacts/priorities.py) ---
  # Reference link of a transition: the first support (link of Csup) in this order.
  # Feet first (a sole is a 6D contact), legs before arms, proximal before distal.
  reference_order: [RFoot, LFoot, RKnee, LKnee, RElbow, LElbow, RHand, LHand]
  # Chains, precedence and soft weights come from models/coman/contacts.yaml.
  # --- detection (stages/contacts/detect.py), on each link's contact point ---
  enter_distance_m: 0.015  # a contact starts below this distance to the nearest surface (m)
  exit_distance_m: 0.03    # ... and ends above this one (hysteresis) (m)
  enter_speed_mps: 0.15    # a contact starts only when the point is slower than this (m/s)
  exit_speed_mps: 0.5      # a contact ends when the point moves faster than this (m/s)
  smooth_window_s: 0.1     # positions are averaged over this window before differentiating (s)
  min_duration_s: 0.15     # contacts and releases shorter than this are discarded (s)
  max_rest_offset_m: 0.04  # largest height of a tracked point above a surface its link rests on (m)
  rest_quantile: 0.25      # quantile of the resting distances taken as that height (-)
  # --- segmentation ---
  merge_interval_s: 0.1    # contact-set changes closer than this form one transition (s)

retarget: {}

postures: {}

transitions: {}

validate: {}
