# lead trace: synthetic:100030
name: batch_10
duration_s: 30.0
set_speed_mps: 16.353923448402522
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_10.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1010
controller:
  profile: safe
