# lead trace: WLTC class 3b, 588-618 s
name: batch_09
duration_s: 30.0
set_speed_mps: 5.016129032258063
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
