# lead trace: synthetic:100173
name: batch_55
duration_s: 30.0
set_speed_mps: 16.45340496186892
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_55.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1055
controller:
  profile: safe
