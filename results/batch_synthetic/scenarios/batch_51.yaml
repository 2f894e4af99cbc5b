# lead trace: synthetic:100160
name: batch_51
duration_s: 30.0
set_speed_mps: 14.473134018783817
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_51.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1051
controller:
  profile: safe
