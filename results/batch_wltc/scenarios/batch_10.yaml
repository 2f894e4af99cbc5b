# lead trace: WLTC class 3b, 592-622 s
name: batch_10
duration_s: 30.0
set_speed_mps: 6.648745519713261
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_10.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1010
controller:
  profile: safe
