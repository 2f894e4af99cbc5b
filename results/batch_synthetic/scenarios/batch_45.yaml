# lead trace: synthetic:100145
name: batch_45
duration_s: 30.0
set_speed_mps: 19.08017047964542
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_45.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1045
controller:
  profile: safe
