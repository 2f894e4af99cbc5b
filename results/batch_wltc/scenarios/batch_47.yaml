# lead trace: WLTC class 3b, 1721-1751 s
name: batch_47
duration_s: 30.0
set_speed_mps: 30.70698924731183
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_47.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1047
controller:
  profile: safe
