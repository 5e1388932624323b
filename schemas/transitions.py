"""Artifacts of the transitions stage: the executable trajectory and the planned contacts per contact stage.

trajectory.parquet — one row per sample (100 Hz), time on the plan's own axis from 0:
    time_s            float64   s
    contact_stage     int32     the contact stage being entered or held
    phase             string    one of PHASES
    contacts          list<string>  the active contact set (link names, schemas.LINKS)
    moving_link       string    the link being moved, "" when none
    base_x .. base_qz float64   floating base pose in the robot obstacle frame (schemas.BASE_COLUMNS; w,x,y,z)
    <joint>           float64   rad, one column per COMAN joint named as in the URDF
    clearance_m       float64   minimum distance of non-contact shapes to the obstacle/floor
    stability_margin_n float64  stability margin on the active support set, N
    torque_ratio      float64   largest static |tau| / effort limit
    transition        string    "C<i>-><i+1>" of the transition the sample belongs to, "" for the first hold
    limb_clearance_m  float64   during "move": the moving limb's distance to obstacle/floor (NaN otherwise)
    self_distance_m   float64   smallest distance of the checked self-collision pairs
    support_drift_m   float64   largest displacement of an active contact frame from where it was made

stage_contacts.parquet — the planned contacts of every contact stage (what validate checks during each hold):
    contact_stage, link, surface, x, y, z, nx, ny, nz   (robot obstacle frame, m; unit outward surface normal)

transitions.parquet — one row per transition Ci -> Ci+1 (the summary):
    transition string, contact_stage int32 (the contact stage entered), added, removed list<string>,
    <phase>_s float64 (duration of each phase of PHASES, 0 when absent), duration_s float64,
    min_clearance_m, min_limb_clearance_m, min_self_distance_m, min_margin_n, max_torque_ratio,
    max_support_drift_m, max_joint_speed_rps  float64

trajectory.mcap — Foxglove JSON, log times on the plan's time axis:
    TOPIC_SCENE       foxglove.SceneUpdate at t = 0: floor, obstacle and COMAN's shapes (frame-locked on link frames)
    TOPIC_LINKS       foxglove.FrameTransforms: WORLD_FRAME -> every COMAN link frame
    TOPIC_CONTACTS    foxglove.SceneUpdate: active contacts (red spheres), the moving link (blue),
                      contact stage/phase text
    TOPIC_JOINTS      foxglove.JointStates: the 23 joint angles
"""

PHASES = ("shift", "lift", "move", "place", "settle", "hold")

TRAJECTORY_COLUMNS = ("time_s", "contact_stage", "phase", "contacts", "moving_link")
TRAJECTORY_METRICS = ("clearance_m", "stability_margin_n", "torque_ratio")
STAGE_CONTACT_COLUMNS = ("contact_stage", "link", "surface", "x", "y", "z", "nx", "ny", "nz")

# Surface names shared by the contact stages (robot and human obstacle frames alike).
SURFACES = ("floor", "obstacle_top", "obstacle_front", "obstacle_back", "obstacle_left", "obstacle_right")

TRAJECTORY_EXTRA = ("transition", "limb_clearance_m", "self_distance_m", "support_drift_m")
SUMMARY_METRICS = ("min_clearance_m", "min_limb_clearance_m", "min_self_distance_m", "min_margin_n",
                   "max_torque_ratio", "max_support_drift_m", "max_joint_speed_rps")

TRAJECTORY = "trajectory.parquet"
STAGE_CONTACTS = "stage_contacts.parquet"
SUMMARY = "transitions.parquet"
MCAP = "trajectory.mcap"
WORLD_FRAME = "obstacle"
TOPIC_SCENE = "/transitions/scene"
TOPIC_LINKS = "/transitions/links"
TOPIC_CONTACTS = "/transitions/contacts"
TOPIC_JOINTS = "/transitions/joints"
