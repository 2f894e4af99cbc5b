# lead trace: synthetic:100144
name: batch_44
duration_s: 30.0
set_speed_mps: 19.621235037408113
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_44.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1044
controller:
  profile: safe
