# lead trace: synthetic:100005
name: batch_01
duration_s: 30.0
set_speed_mps: 9.737038810257713
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_01.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1001
controller:
  profile: safe
