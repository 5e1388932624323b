clock_offset_s: -0.8536
xsens_to_obstacle:
  translation: [-0.899291, 0.127028, 0.0]
  yaw_deg: 10.932479
  rotation:
  - [0.981851364, -0.189652048, 0.0]
  - [0.189652048, 0.981851364, 0.0]
  - [0.0, 0.0, 1.0]
  quaternion_wxyz: [0.995452501, 0.0, 0.0, 0.095259215]
motive_to_obstacle:
  translation: [0.322468, -0.517292, 0.0]
  rotation:
  - [0.810123958, 0.0, -0.586258623]
  - [-0.586258623, 0.0, -0.810123958]
  - [0.0, 1.0, 0.0]
  quaternion_wxyz: [0.672704236, 0.672704236, -0.217873841, -0.217873841]
seed: 1
body_height: 1.75
table_size: [0.8, 3.8, 0.65]
xsens_frames: 2211
optitrack_frames: 2827
xsens_time_span_s: [0.0, 22.1]
optitrack_time_span_s_on_xsens_clock: [-0.8536, 22.6964]
