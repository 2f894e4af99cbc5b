# lead trace: synthetic:100036
name: batch_12
duration_s: 30.0
set_speed_mps: 17.851448082950416
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_12.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1012
controller:
  profile: safe
