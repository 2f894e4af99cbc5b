# lead trace: synthetic:100010
name: batch_03
duration_s: 30.0
set_speed_mps: 17.01642638657262
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_03.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1003
controller:
  profile: safe
