# lead trace: synthetic:100069
name: batch_24
duration_s: 30.0
set_speed_mps: 13.074386736904186
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_24.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1024
controller:
  profile: safe
