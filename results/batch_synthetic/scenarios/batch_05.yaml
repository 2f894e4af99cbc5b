# lead trace: synthetic:100015
name: batch_05
duration_s: 30.0
set_speed_mps: 11.475328602761207
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_05.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1005
controller:
  profile: safe
