# lead trace: synthetic:100045
name: batch_14
duration_s: 30.0
set_speed_mps: 16.195013776969052
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_14.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1014
controller:
  profile: safe
