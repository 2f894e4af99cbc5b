# lead trace: synthetic:100124
name: batch_40
duration_s: 30.0
set_speed_mps: 14.866757377655889
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_40.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1040
controller:
  profile: safe
