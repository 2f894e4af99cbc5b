# lead trace: synthetic:100064
name: batch_23
duration_s: 30.0
set_speed_mps: 12.972719567231916
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_23.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1023
controller:
  profile: safe
