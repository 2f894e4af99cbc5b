# lead trace: WLTC class 3b, 1015-1045 s
name: batch_27
duration_s: 30.0
set_speed_mps: 5.658602150537634
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_27.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1027
controller:
  profile: safe
