# lead trace: WLTC class 3b, 5-35 s
name: batch_01
duration_s: 30.0
set_speed_mps: 5.995519713261648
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
