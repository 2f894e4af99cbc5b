# lead trace: synthetic:100060
name: batch_22
duration_s: 30.0
set_speed_mps: 23.876397117695372
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_22.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1022
controller:
  profile: safe
