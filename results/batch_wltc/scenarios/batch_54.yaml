# lead trace: WLTC class 3b, 1766-1796 s
name: batch_54
duration_s: 30.0
set_speed_mps: 11.356630824372761
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_54.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1054
controller:
  profile: safe
