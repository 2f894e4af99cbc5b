# lead trace: synthetic:100116
name: batch_37
duration_s: 30.0
set_speed_mps: 16.97790382270902
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_37.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1037
controller:
  profile: safe
