# lead trace: synthetic:100004
name: batch_00
duration_s: 30.0
set_speed_mps: 11.393254026062431
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_00.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1000
controller:
  profile: safe
