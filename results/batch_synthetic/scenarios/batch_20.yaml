# lead trace: synthetic:100057
name: batch_20
duration_s: 30.0
set_speed_mps: 16.154247123333743
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_20.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1020
controller:
  profile: safe
