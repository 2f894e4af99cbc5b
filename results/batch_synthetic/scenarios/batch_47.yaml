# lead trace: synthetic:100151
name: batch_47
duration_s: 30.0
set_speed_mps: 17.162509953163987
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_47.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1047
controller:
  profile: safe
