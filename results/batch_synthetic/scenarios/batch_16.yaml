# lead trace: synthetic:100050
name: batch_16
duration_s: 30.0
set_speed_mps: 25.28840059485295
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_16.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1016
controller:
  profile: safe
