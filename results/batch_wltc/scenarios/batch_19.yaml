# lead trace: WLTC class 3b, 762-792 s
name: batch_19
duration_s: 30.0
set_speed_mps: 13.007168458781361
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_19.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1019
controller:
  profile: safe
