# lead trace: WLTC class 3b, 195-225 s
name: batch_06
duration_s: 30.0
set_speed_mps: 9.134408602150536
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_06.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1006
controller:
  profile: safe
