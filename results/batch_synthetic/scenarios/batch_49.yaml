# lead trace: synthetic:100154
name: batch_49
duration_s: 30.0
set_speed_mps: 25.578801499313833
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_49.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1049
controller:
  profile: safe
