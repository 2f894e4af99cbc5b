# lead trace: WLTC class 3b, 75-105 s
name: batch_03
duration_s: 30.0
set_speed_mps: 5.9560931899641565
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_03.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1003
controller:
  profile: safe
