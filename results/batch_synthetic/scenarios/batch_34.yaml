# lead trace: synthetic:100107
name: batch_34
duration_s: 30.0
set_speed_mps: 18.50840833691607
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_34.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1034
controller:
  profile: safe
