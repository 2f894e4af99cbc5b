# lead trace: synthetic:100112
name: batch_35
duration_s: 30.0
set_speed_mps: 11.16395568242657
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_35.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1035
controller:
  profile: safe
