# lead trace: synthetic:100119
name: batch_39
duration_s: 30.0
set_speed_mps: 10.82784255279705
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_39.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1039
controller:
  profile: safe
