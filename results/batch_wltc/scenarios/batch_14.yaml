# lead trace: WLTC class 3b, 639-669 s
name: batch_14
duration_s: 30.0
set_speed_mps: 11.277777777777777
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_14.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1014
controller:
  profile: safe
