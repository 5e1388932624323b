# mcplan default parameters, grouped by stage.  Every tunable number of a
# stage lives here with its unit and meaning.  Override with
# `--config FILE` (same layout, any subset) or `--set stage.key=value`.
# The effective parameters of a stage are part of its params digest.

model:
  friction: 0.5            # Coulomb friction coefficient, planner and MuJoCo alike (-)

ingest: {}

contacts:
  # --- transition rule (stages/contacts/priorities.py) ---
  # Reference link of a transition: the first support (link of Csup) in this order.
  # Feet first (a sole is a 6D contact), legs before arms, proximal before distal.
  reference_order: [RFoot, LFoot, RKnee, LKnee, RElbow, LElbow, RHand, LHand]
  # Kinematic chains and precedence, used while models/coman/contacts.yaml is absent:
  # contact links of each chain, highest precedence (most proximal) first.
  chains:
    left_arm: [LElbow, LHand]
    right_arm: [RElbow, RHand]
    left_leg: [LKnee, LFoot]
    right_leg: [RKnee, RFoot]
  # Soft weight of each link inside its chain (-); a contact weighs weight/weight(dominant).
  weights: {LElbow: 1.0, RElbow: 1.0, LHand: 0.1, RHand: 0.1, LKnee: 1.0, RKnee: 1.0, LFoot: 0.1, RFoot: 0.1}

retarget: {}

postures: {}

transitions: {}

validate: {}
