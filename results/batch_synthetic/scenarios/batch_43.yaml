# lead trace: synthetic:100141
name: batch_43
duration_s: 30.0
set_speed_mps: 23.086380642206358
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_43.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1043
controller:
  profile: safe
