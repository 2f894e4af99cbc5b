# Closing on a slow lead at highway speed with the long-range camera (448 x 224 px,
# 60 deg) and its ensemble: the lead drives 12 m/s, the ego comes up at 28 m/s from
# 150 m, beyond the camera's 100 m range. Issue #13's closed-loop case.
name: highway_approach
duration_s: 30.0
set_speed_mps: 28.0
initial_headway_m: 150.0
initial_relative_speed_mps: -16.0    # lead 12 m/s, ego 28 m/s
lead:
  profile: constant
  speed_mps: 12.0
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: long_range
checkpoint: long_range
seed: 13
