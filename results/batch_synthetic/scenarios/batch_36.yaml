# lead trace: synthetic:100114
name: batch_36
duration_s: 30.0
set_speed_mps: 11.305908183352171
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_36.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1036
controller:
  profile: safe
