# lead trace: synthetic:100097
name: batch_31
duration_s: 30.0
set_speed_mps: 12.109103839817735
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_31.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1031
controller:
  profile: safe
