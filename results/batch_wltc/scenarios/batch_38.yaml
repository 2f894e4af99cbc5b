# lead trace: WLTC class 3b, 1138-1168 s
name: batch_38
duration_s: 30.0
set_speed_mps: 8.164874551971327
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_38.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1038
controller:
  profile: safe
