# lead trace: synthetic:100052
name: batch_18
duration_s: 30.0
set_speed_mps: 14.877763488979362
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_18.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1018
controller:
  profile: safe
