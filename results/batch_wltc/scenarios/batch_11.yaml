# lead trace: WLTC class 3b, 595-625 s
name: batch_11
duration_s: 30.0
set_speed_mps: 7.8485663082437265
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_11.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1011
controller:
  profile: safe
