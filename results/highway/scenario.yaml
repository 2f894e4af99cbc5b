name: highway_approach
duration_s: 30.0
set_speed_mps: 28.0
initial_headway_m: 150.0
initial_relative_speed_mps: -16.0
lead:
  profile: constant
  speed_mps: 12.0
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: long_range
seed: 13
controller:
  profile: safe
checkpoint: long_range
