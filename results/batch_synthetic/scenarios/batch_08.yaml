# lead trace: synthetic:100021
name: batch_08
duration_s: 30.0
set_speed_mps: 13.865362100991618
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_08.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1008
controller:
  profile: safe
