# lead trace: synthetic:100125
name: batch_41
duration_s: 30.0
set_speed_mps: 16.180785364455623
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_41.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1041
controller:
  profile: safe
