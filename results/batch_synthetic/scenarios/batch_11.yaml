# lead trace: synthetic:100033
name: batch_11
duration_s: 30.0
set_speed_mps: 12.727569644377557
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_11.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1011
controller:
  profile: safe
