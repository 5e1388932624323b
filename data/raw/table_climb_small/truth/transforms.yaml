clock_offset_s: -0.8536
xsens_to_obstacle:
  translation: [-0.914303, 0.087909, 0.0]
  yaw_deg: 12.942677
  rotation:
  - [0.974594634, -0.223976113, 0.0]
  - [0.223976113, 0.974594634, 0.0]
  - [0.0, 0.0, 1.0]
  quaternion_wxyz: [0.99362836, 0.0, 0.0, 0.11270618]
motive_to_obstacle:
  translation: [-0.622754, 0.415353, 0.0]
  rotation:
  - [0.84201275, 0.0, 0.539457625]
  - [0.539457625, 0.0, -0.84201275]
  - [0.0, 1.0, 0.0]
  quaternion_wxyz: [0.678603852, 0.678603852, 0.19873805, 0.19873805]
seed: 2
body_height: 1.6
table_size: [0.8, 3.8, 0.55]
xsens_frames: 1327
optitrack_frames: 2356
xsens_time_span_s: [0.0, 22.1]
optitrack_time_span_s_on_xsens_clock: [-0.8536, 22.6964]
