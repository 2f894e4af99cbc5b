# lead trace: WLTC class 3b, 1039-1069 s
name: batch_29
duration_s: 30.0
set_speed_mps: 10.12007168458781
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_29.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1029
controller:
  profile: safe
