# A few seconds of the step scenario, for smoke tests and CI.
name: short
duration_s: 4.0
set_speed_mps: 20.0
initial_headway_m: 20.0
initial_relative_speed_mps: -3.0
lead:
  profile: constant
  speed_mps: 15.0
seed: 3
