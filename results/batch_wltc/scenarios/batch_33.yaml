# lead trace: WLTC class 3b, 1112-1142 s
name: batch_33
duration_s: 30.0
set_speed_mps: 12.418458781362006
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_33.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1033
controller:
  profile: safe
