# lead trace: synthetic:100147
name: batch_46
duration_s: 30.0
set_speed_mps: 18.127739329398686
initial_headway_m: 5.0
initial_relative_speed_mps: -5.0
lead:
  profile: csv
  csv: batch_46.lead.csv
camera:
  vehicle: sedan
  weather: ClearNoon
  rig: default
seed: 1046
controller:
  profile: safe
