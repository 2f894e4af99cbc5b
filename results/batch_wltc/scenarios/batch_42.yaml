# lead trace: WLTC class 3b, 1147-1177 s
name: batch_42
duration_s: 30.0
set_speed_mps: 12.076164874551967
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_42.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1042
controller:
  profile: safe
