# lead trace: synthetic:100163
name: batch_52
duration_s: 30.0
set_speed_mps: 15.817929668220149
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_52.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1052
controller:
  profile: safe
