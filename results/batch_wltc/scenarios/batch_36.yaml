# lead trace: WLTC class 3b, 1124-1154 s
name: batch_36
duration_s: 30.0
set_speed_mps: 7.1756272401433705
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_36.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1036
controller:
  profile: safe
