# mcplan default parameters, grouped by stage.  Every tunable number of a
# stage lives here with its unit and meaning.  Override with
# `--config FILE` (same layout, any subset) or `--set stage.key=value`.
# The effective parameters of a stage are part of its params digest.

model:
  friction: 0.5            # Coulomb friction coefficient, planner and MuJoCo alike (-)

ingest: {}

contacts: {}

retarget: {}

postures: {}

transitions: {}

validate: {}
