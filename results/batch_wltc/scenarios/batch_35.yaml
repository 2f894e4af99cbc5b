# lead trace: WLTC class 3b, 1122-1152 s
name: batch_35
duration_s: 30.0
set_speed_mps: 8.062724014336919
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_35.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1035
controller:
  profile: safe
