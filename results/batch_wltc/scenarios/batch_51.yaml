# lead trace: WLTC class 3b, 1758-1788 s
name: batch_51
duration_s: 30.0
set_speed_mps: 16.620071684587813
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_51.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1051
controller:
  profile: safe
