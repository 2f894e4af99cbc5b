# lead trace: WLTC class 3b, 79-109 s
name: batch_04
duration_s: 30.0
set_speed_mps: 4.597670250896057
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_04.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1004
controller:
  profile: safe
