# lead trace: synthetic:100105
name: batch_33
duration_s: 30.0
set_speed_mps: 17.746470872655014
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_33.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1033
controller:
  profile: safe
