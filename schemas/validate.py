"""Artifacts of the validate stage: the plan played on COMAN in MuJoCo, and the verdict.

sim.parquet — one row per logged sample (validate.log_rate_hz), time on the plan's own axis:
    time_s            float64   s; 0 = the plan's first sample (after settling), then the final hold
    segment           string    "plan" while the trajectory plays, "final_hold" after it
    contact_stage     int32     the planned contact stage at that instant
    base_x .. base_qz float64   simulated floating base (Waist) pose, robot obstacle frame (schemas.BASE_COLUMNS)
    <joint>           float64   simulated joint angle (rad), one column per COMAN joint named as in the URDF
    force_<Link>_n    float64   normal force between the link's touching shape and floor/obstacle (N), per LINKS
    track_<Link>_m    float64   distance of the link's contact frame from its planned position (m), per LINKS
    slide_<Link>_mps  float64   sliding speed at the link's contacts: the normal-force-weighted tangential speed of
                                the robot's material points there (m/s, 0 when not touching), per LINKS
    friction_<Link>_n float64   magnitude of the friction force on the link's touching shape: the tangential part
                                of its contact forces (N, 0 when not touching; at most mu x force_<Link>_n), per LINKS
    base_error_m      float64   distance of the simulated base from the planned base (m)
    base_angle_deg    float64   rotation between simulated and planned base orientation (deg)
    penetration_m     float64   deepest robot-environment penetration at that instant (m, 0 when none)
    torque_ratio      float64   largest |servo torque| / effort limit over the joints (-)

validation.json —
    {"verdict": "pass" | "fail",
     "failed": [criterion names],
     "criteria": {name: {"value", "threshold", "passed", "comparison" ("<=" or ">="), "unit", "detail"?}},
     "contact_stages": [{"contact_stage", "time_s" (mid-hold instant), "contacts": [{"link", "surface", "force_n",
                 "distance_m", "touching_surface", "passed"}], "unplanned": {shape: force_n}, "passed"}],
     "settle": {"lift_m", "time_s", "base_drop_m"}, "duration_s", "samples"}
    No wall-clock time appears inside; the runner's manifest records timings.

sim.mcap — topics below (Foxglove JSON, log times = time_s).

sim.mp4 — only with validate.video (`--video`): H.264, yuv420p, validate.video_size pixels at validate.video_fps,
    one frame per video_speed x mcap_rate_hz / video_fps sim.mcap samples (stages/validate/video.py).
"""

from schemas import LINKS

SEGMENTS = ("plan", "final_hold")

FORCE_COLUMNS = tuple(f"force_{link}_n" for link in LINKS)
TRACK_COLUMNS = tuple(f"track_{link}_m" for link in LINKS)
SLIDE_COLUMNS = tuple(f"slide_{link}_mps" for link in LINKS)
FRICTION_COLUMNS = tuple(f"friction_{link}_n" for link in LINKS)
SIM_METRICS = ("base_error_m", "base_angle_deg", "penetration_m", "torque_ratio")

# Criterion names of validation.json, in report order.
CRITERIA = (
    "no_fall_base_position",     # m, <=
    "no_fall_base_angle",        # deg, <=
    "no_fall_trunk_contact",     # N, <=
    "contact_fidelity_force",    # N, >= (weakest planned contact at mid-hold)
    "contact_fidelity_position",  # m, <=
    "unplanned_contact",         # N, <=
    "final_floor_contact",       # N, <=
    "final_base_drift",          # m, <=
    "max_penetration",           # m, <=
    "support_slip",              # m, <=
    "tracking_error",            # m, <= (mean)
    "servo_saturation",          # fraction, <= (worst joint)
)

VALIDATION = "validation.json"
SIM = "sim.parquet"
MCAP = "sim.mcap"
VIDEO = "sim.mp4"

# MCAP topics of sim.mcap.
TOPIC_TRANSFORMS = "/sim/tf"            # foxglove.FrameTransforms: world -> every robot body
TOPIC_JOINTS = "/sim/joints"            # foxglove.JointStates: angle, velocity, servo torque
TOPIC_SCENE = "/sim/scene"              # foxglove.SceneUpdate: floor, obstacle, robot shapes (frame-locked)
TOPIC_CONTACTS = "/sim/contacts"        # foxglove.SceneUpdate: contact points and force arrows
WORLD_FRAME = "world"
