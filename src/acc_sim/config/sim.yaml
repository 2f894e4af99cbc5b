sim_node:
  ros__parameters:
    scenario: step          # shipped name or path to a scenario YAML
    # scenario_set: ['seed=3', 'camera.weather=Fog']   # KEY=VALUE overrides (default none)
    mode: lockstep          # lockstep | realtime
    rate: 1.0               # real-time factor (realtime mode)
    deadline_s: 30.0        # lockstep wait before a missed deadline [s, wall]
    wait_for_nodes: [perception_node, controller_node]   # ready = all contract topics up
    startup_timeout_s: 60.0
    settle_s: 1.0
    exit_on_finish: true
    strict_lockstep: true   # lockstep: a missed deadline fails the run (non-zero exit)
    command_timeout_s: 1.0  # real time: no new command this long (sim time) -> brake
    timeout_accel_mps2: -3.0
