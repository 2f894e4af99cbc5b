# lead trace: synthetic:100076
name: batch_26
duration_s: 30.0
set_speed_mps: 23.131595695734564
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_26.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1026
controller:
  profile: safe
