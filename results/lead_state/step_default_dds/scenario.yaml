name: step
duration_s: 60.0
set_speed_mps: 20.0
initial_headway_m: 25.0
initial_relative_speed_mps: -5.0
lead:
  profile: step
  speed_mps: 15.0
  speed_after_mps: 25.0
  step_time_s: 30.0
  accel_mps2: 2.0
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 7
controller:
  profile: safe
