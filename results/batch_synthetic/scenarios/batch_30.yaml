# lead trace: synthetic:100095
name: batch_30
duration_s: 30.0
set_speed_mps: 18.15858029656959
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_30.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1030
controller:
  profile: safe
