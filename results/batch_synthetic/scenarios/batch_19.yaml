# lead trace: synthetic:100053
name: batch_19
duration_s: 30.0
set_speed_mps: 15.52634467049181
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_19.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1019
controller:
  profile: safe
