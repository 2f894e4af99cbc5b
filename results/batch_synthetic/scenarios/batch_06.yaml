# lead trace: synthetic:100016
name: batch_06
duration_s: 30.0
set_speed_mps: 9.485679560251894
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_06.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1006
controller:
  profile: safe
