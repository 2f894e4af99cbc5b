# lead trace: synthetic:100168
name: batch_54
duration_s: 30.0
set_speed_mps: 14.84518103897148
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_54.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1054
controller:
  profile: safe
