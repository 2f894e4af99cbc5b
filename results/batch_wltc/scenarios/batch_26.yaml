# lead trace: WLTC class 3b, 1014-1044 s
name: batch_26
duration_s: 30.0
set_speed_mps: 5.185483870967742
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_26.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1026
controller:
  profile: safe
