# lead trace: WLTC class 3b, 1753-1783 s
name: batch_49
duration_s: 30.0
set_speed_mps: 19.339605734767023
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_49.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1049
controller:
  profile: safe
