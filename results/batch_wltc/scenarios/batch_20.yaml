# lead trace: WLTC class 3b, 763-793 s
name: batch_20
duration_s: 30.0
set_speed_mps: 13.430107526881722
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_20.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1020
controller:
  profile: safe
