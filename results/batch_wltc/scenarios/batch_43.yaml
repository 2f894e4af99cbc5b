# lead trace: WLTC class 3b, 1150-1180 s
name: batch_43
duration_s: 30.0
set_speed_mps: 13.567204301075266
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_43.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1043
controller:
  profile: safe
