# lead trace: synthetic:100018
name: batch_07
duration_s: 30.0
set_speed_mps: 12.726377630371525
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_07.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1007
controller:
  profile: safe
