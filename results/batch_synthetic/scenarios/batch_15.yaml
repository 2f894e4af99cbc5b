# lead trace: synthetic:100046
name: batch_15
duration_s: 30.0
set_speed_mps: 14.15516089503414
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_15.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1015
controller:
  profile: safe
