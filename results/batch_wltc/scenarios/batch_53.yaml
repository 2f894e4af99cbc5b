# lead trace: WLTC class 3b, 1761-1791 s
name: batch_53
duration_s: 30.0
set_speed_mps: 14.821684587813618
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_53.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1053
controller:
  profile: safe
