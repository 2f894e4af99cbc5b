# lead trace: synthetic:100014
name: batch_04
duration_s: 30.0
set_speed_mps: 19.015811104251128
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_04.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1004
controller:
  profile: safe
