# lead trace: synthetic:100083
name: batch_28
duration_s: 30.0
set_speed_mps: 14.166275580225875
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_28.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1028
controller:
  profile: safe
