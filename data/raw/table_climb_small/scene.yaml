# Synthetic demonstration written by `mcplan synth` (see truth/README.md).
# human.xsens_to_obstacle is approximate, as a user would measure it; the true
# transform is in truth/transforms.yaml.
human:
  body_height: 1.6
  obstacle:
    size: [0.8, 3.8, 0.55]
    markers: [TableCorner, TableA, TableB]
    corner_marker_position: [0.0, 1.9, 0.55]
    marker_positions:
      TableCorner: [0.0, 1.9, 0.55]
      TableA: [0.0, -1.9, 0.55]
      TableB: [0.8, 1.9, 0.55]
  optitrack: {up_axis: y}
  xsens_to_obstacle:
    translation: [-0.9, 0.1, 0.0]
    yaw_deg: 12.0
  skin_markers: {LHand: LHandBack, RHand: RHandBack, LElbow: LOlecranon, RElbow: ROlecranon,
    LKnee: LPatella, RKnee: RPatella, LFoot: LHeel, RFoot: RHeel}
robot:
  obstacle:
    size: [0.8, 1.2, 0.25]
  start_distance: 0.22
