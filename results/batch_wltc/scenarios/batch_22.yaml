# lead trace: WLTC class 3b, 953-983 s
name: batch_22
duration_s: 30.0
set_speed_mps: 9.455197132616489
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_22.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1022
controller:
  profile: safe
