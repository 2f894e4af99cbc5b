# lead trace: WLTC class 3b, 1751-1781 s
name: batch_48
duration_s: 30.0
set_speed_mps: 20.308243727598565
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_48.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1048
controller:
  profile: safe
