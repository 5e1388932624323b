"""Artifacts of the transitions stage: the executable trajectory and the planned contacts per stage.

trajectory.parquet — one row per sample (100 Hz), time on the plan's own axis from 0:
    time_s            float64   s
    stage             int32     the stage being entered or held
    phase             string    one of PHASES
    contacts          list<string>  the active contact set (link names, schemas.LINKS)
    moving_link       string    the link being moved, "" when none
    base_x .. base_qz float64   floating base pose in the robot obstacle frame (schemas.BASE_COLUMNS; w,x,y,z)
    <joint>           float64   rad, one column per COMAN joint named as in the URDF
    clearance_m       float64   minimum distance of non-contact shapes to the obstacle/floor
    stability_margin_n float64  stability margin on the active support set, N
    torque_ratio      float64   largest static |tau| / effort limit

stage_contacts.parquet — the planned contacts of every stage (what validate checks during each hold):
    stage, link, surface, x, y, z, nx, ny, nz   (robot obstacle frame, m; unit outward surface normal)
"""

PHASES = ("shift", "lift", "move", "place", "settle", "hold")

TRAJECTORY_COLUMNS = ("time_s", "stage", "phase", "contacts", "moving_link")
TRAJECTORY_METRICS = ("clearance_m", "stability_margin_n", "torque_ratio")
STAGE_CONTACT_COLUMNS = ("stage", "link", "surface", "x", "y", "z", "nx", "ny", "nz")

# Surface names shared by the contact stages (robot and human obstacle frames alike).
SURFACES = ("floor", "obstacle_top", "obstacle_front", "obstacle_back", "obstacle_left", "obstacle_right")
