# lead trace: synthetic:100155
name: batch_50
duration_s: 30.0
set_speed_mps: 19.727453391440704
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_50.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1050
controller:
  profile: safe
