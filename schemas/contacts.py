"""Artifacts of the contacts stage (data/processed/<demo>/contacts/).

contacts.parquet — long format, one row per time sample and contact link:
    time_s       float64  seconds on the stage's time axis (the Xsens clock when
                          Xsens is present, else the OptiTrack clock)
    link         string   one of schemas.LINKS
    in_contact   bool     the final state (automatic, or a tags.csv override)
    surface      string   nearest surface (SURFACES); null where no recording covers the link
    distance_m   float64  signed distance of the link's contact point to that surface (NaN: not covered)
    speed_mps    float64  speed of the contact point (NaN: not covered)
    source       string   where the contact point came from: "markers", "xsens" or "none"
    tagged       bool     the state comes from tags.csv

contact_stages.parquet — one row per contact stage C0..Cn; list columns hold link names
in schemas.LINKS order.  The transition columns describe Ci-1 -> Ci (C0
is entered from itself: support = contacts, nothing added or removed):
    contact_stage   int32    i of Ci
    t_start, t_end  float64  seconds; Ci ends where Ci+1 starts
    contacts        list<string>  the contact set Ci
    surfaces        list<string>  the surface each contact touches (aligned with contacts)
    support         list<string>  Csup = Ci-1 ∩ Ci
    added, removed  list<string>
    reference_link  string   a support the posture tasks are expressed relative to (null: no support)
    high, low       list<string>  dominant contacts of the high / low priority chains
    dominant        list<string>  per contact: the dominant contact of its chain (aligned with contacts)
    weights         list<float64> per contact: soft weight relative to its dominant (aligned with contacts)
  Metadata: rest_offsets_m, reference_order (the rule's link order: the postures stage applies it to the
  contact stages of the robot's plan).

contact_points.parquet — one row per contact stage and contact link, averaged over the contact stage:
    contact_stage int32, link string, surface string,
    x, y, z      float64  contact point on its surface, obstacle frame (m)
    nx, ny, nz   float64  outward surface normal
    samples      int32    number of samples averaged
    spread_m     float64  RMS distance of those samples from their mean (m)

contacts.mcap — topics below (Foxglove JSON).
"""

from __future__ import annotations

import pyarrow as pa

# Surfaces of the obstacle frame: the floor, then the box faces (front is the near face x = 0,
# left the face at y = +width/2).
SURFACES = ("floor", "obstacle_top", "obstacle_front", "obstacle_back", "obstacle_left", "obstacle_right")
SOURCES = ("markers", "xsens", "none")

_links = pa.list_(pa.string())

CONTACTS_SCHEMA = pa.schema([
    ("time_s", pa.float64()), ("link", pa.string()), ("in_contact", pa.bool_()), ("surface", pa.string()),
    ("distance_m", pa.float64()), ("speed_mps", pa.float64()), ("source", pa.string()), ("tagged", pa.bool_()),
])

CONTACT_STAGES_SCHEMA = pa.schema([
    ("contact_stage", pa.int32()), ("t_start", pa.float64()), ("t_end", pa.float64()),
    ("contacts", _links), ("surfaces", _links), ("support", _links), ("added", _links), ("removed", _links),
    ("reference_link", pa.string()), ("high", _links), ("low", _links), ("dominant", _links),
    ("weights", pa.list_(pa.float64())),
])

CONTACT_POINTS_SCHEMA = pa.schema([
    ("contact_stage", pa.int32()), ("link", pa.string()), ("surface", pa.string()),
    ("x", pa.float64()), ("y", pa.float64()), ("z", pa.float64()),
    ("nx", pa.float64()), ("ny", pa.float64()), ("nz", pa.float64()),
    ("samples", pa.int32()), ("spread_m", pa.float64()),
])

CONTACTS = "contacts.parquet"
CONTACT_STAGES = "contact_stages.parquet"
CONTACT_POINTS = "contact_points.parquet"
MCAP = "contacts.mcap"

# MCAP topics of contacts.mcap.
TOPIC_SCENE = "/contacts/scene"        # foxglove.SceneUpdate: obstacle, floor, contact points (red when in contact)
TOPIC_CONTACT_STAGE = "/contacts/contact_stage"  # foxglove.SceneUpdate: the current contact stage as text
