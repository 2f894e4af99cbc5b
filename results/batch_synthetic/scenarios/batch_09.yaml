# lead trace: synthetic:100023
name: batch_09
duration_s: 30.0
set_speed_mps: 12.837911925789419
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_09.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1009
controller:
  profile: safe
