# lead trace: synthetic:100041
name: batch_13
duration_s: 30.0
set_speed_mps: 16.712682507174783
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_13.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1013
controller:
  profile: safe
