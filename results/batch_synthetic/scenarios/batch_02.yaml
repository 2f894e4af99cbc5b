# lead trace: synthetic:100008
name: batch_02
duration_s: 30.0
set_speed_mps: 15.46263994379635
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_02.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1002
controller:
  profile: safe
