# lead trace: WLTC class 3b, 1717-1747 s
name: batch_45
duration_s: 30.0
set_speed_mps: 32.115591397849464
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_45.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1045
controller:
  profile: safe
