# lead trace: synthetic:100081
name: batch_27
duration_s: 30.0
set_speed_mps: 11.10463337827629
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_27.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1027
controller:
  profile: safe
