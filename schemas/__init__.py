"""The data contracts: one module per stage's artifacts, plus the MCAP topics.

This package is the single source of truth for column names and schema
versions; stages import their names from here.  Bump SCHEMA_VERSION when a
column is renamed, removed or changes meaning (adding columns is compatible).
"""

SCHEMA_VERSION = "2.0"

LINKS = ("LFoot", "RFoot", "LHand", "RHand", "LElbow", "RElbow", "LKnee", "RKnee")
BASE_COLUMNS = ("base_x", "base_y", "base_z", "base_qw", "base_qx", "base_qy", "base_qz")
