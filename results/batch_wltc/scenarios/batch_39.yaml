# lead trace: WLTC class 3b, 1140-1170 s
name: batch_39
duration_s: 30.0
set_speed_mps: 9.025985663082437
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_39.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1039
controller:
  profile: safe
