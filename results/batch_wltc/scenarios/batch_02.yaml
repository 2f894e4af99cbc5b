# lead trace: WLTC class 3b, 6-36 s
name: batch_02
duration_s: 30.0
set_speed_mps: 6.3915770609318985
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_02.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1002
controller:
  profile: safe
