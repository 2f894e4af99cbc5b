# lead trace: WLTC class 3b, 1477-1507 s
name: batch_44
duration_s: 30.0
set_speed_mps: 8.228494623655914
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_44.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1044
controller:
  profile: safe
