# lead trace: synthetic:100128
name: batch_42
duration_s: 30.0
set_speed_mps: 13.111397394384035
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_42.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1042
controller:
  profile: safe
