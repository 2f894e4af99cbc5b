# lead trace: synthetic:100051
name: batch_17
duration_s: 30.0
set_speed_mps: 9.949597570925
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_17.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1017
controller:
  profile: safe
