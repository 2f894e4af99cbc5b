# lead trace: WLTC class 3b, 961-991 s
name: batch_24
duration_s: 30.0
set_speed_mps: 7.0797491039426514
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_24.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1024
controller:
  profile: safe
