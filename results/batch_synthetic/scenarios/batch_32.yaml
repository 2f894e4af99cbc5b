# lead trace: synthetic:100101
name: batch_32
duration_s: 30.0
set_speed_mps: 15.216492512389426
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_32.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1032
controller:
  profile: safe
