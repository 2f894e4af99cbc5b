# lead trace: synthetic:100152
name: batch_48
duration_s: 30.0
set_speed_mps: 15.922379513238093
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_48.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1048
controller:
  profile: safe
