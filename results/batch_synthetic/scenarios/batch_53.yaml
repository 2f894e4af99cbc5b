# lead trace: synthetic:100167
name: batch_53
duration_s: 30.0
set_speed_mps: 15.854533304152572
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_53.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1053
controller:
  profile: safe
