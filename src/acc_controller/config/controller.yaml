# controller_node parameters; defaults are the paper's (Section IV-B).
controller_node:
  ros__parameters:
    horizon_steps: 3            # N
    step_s: 1.0                 # Dt [s]
    stop_distance_m: 15.0       # d_s [m]
    time_headway_s: 0.0         # T_s [s]
    r1: 1.0
    r2: 5.0
    q1: 5.0
    q2: 1.0
    rho: 50.0
    epsilon: [0.2, 0.4, 0.6]    # eps_1..eps_N
    speed_min_mps: 0.0
    speed_max_mps: 34.0
    accel_min_mps2: -6.0
    accel_max_mps2: 6.0
    fallback_accel_mps2: -2.0   # braking when the QP fails or inputs are stale [m/s^2]
    control_period_s: 0.5       # MPC recomputed every 0.5 s
    estimate_timeout_s: 1.0
    odom_timeout_s: 1.0
    set_speed_mps: 20.0
    emergency_brake: false      # not in the paper: a_min when p - z sigma cannot absorb the closing speed
    emergency_sigma: 2.0
    emergency_reaction_s: 1.0   # control period + actuator lag [s]
