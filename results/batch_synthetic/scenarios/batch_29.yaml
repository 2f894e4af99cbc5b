# lead trace: synthetic:100091
name: batch_29
duration_s: 30.0
set_speed_mps: 20.21499978774053
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_29.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1029
controller:
  profile: safe
