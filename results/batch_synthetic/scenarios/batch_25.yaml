# lead trace: synthetic:100071
name: batch_25
duration_s: 30.0
set_speed_mps: 12.935870422065522
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_25.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1025
controller:
  profile: safe
