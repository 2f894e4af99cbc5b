# lead trace: synthetic:100117
name: batch_38
duration_s: 30.0
set_speed_mps: 14.849671607258633
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_38.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1038
controller:
  profile: safe
