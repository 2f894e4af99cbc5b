# lead trace: WLTC class 3b, 637-667 s
name: batch_13
duration_s: 30.0
set_speed_mps: 11.8494623655914
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_13.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1013
controller:
  profile: safe
