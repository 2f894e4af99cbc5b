# lead trace: WLTC class 3b, 196-226 s
name: batch_07
duration_s: 30.0
set_speed_mps: 9.517921146953405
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
