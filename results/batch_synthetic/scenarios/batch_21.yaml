# lead trace: synthetic:100059
name: batch_21
duration_s: 30.0
set_speed_mps: 17.428958881130743
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_21.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1021
controller:
  profile: safe
