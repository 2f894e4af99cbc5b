# lead trace: WLTC class 3b, 1718-1748 s
name: batch_46
duration_s: 30.0
set_speed_mps: 31.77956989247312
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_46.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1046
controller:
  profile: safe
