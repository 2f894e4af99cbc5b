# controller_node parameters. The weights, risks and limits are the paper's (Section IV-B).
# profile picks the formulation (acc_controller/profiles.py):
#   safe  (default): slack priority + prediction filter + eps_1 = 0.05, safety first
#   paper          : the published formulation unchanged (Prop. 2 + L1 slack)
#   idm            : a baseline, the Intelligent Driver Model on the filter's mean
# Setting slack, prediction, planner or epsilon here as well would override the profile's choice.
controller_node:
  ros__parameters:
    profile: safe
    horizon_steps: 3            # N
    step_s: 1.0                 # Dt [s]
    stop_distance_m: 15.0       # d_s [m]
    time_headway_s: 0.0         # T_s [s]
    r1: 1.0
    r2: 5.0
    q1: 5.0
    q2: 1.0
    rho: 50.0
    # epsilon (eps_1..eps_N) is the profile's: safe [0.05, 0.4, 0.6], paper and idm
    # [0.2, 0.4, 0.6]; approach_decel_mps2 too: safe 1.0, paper and idm 0 (off). Setting
    # either here would override the profile's choice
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
    lead_range_max_m: 25.0      # perception's range R: P(d > R) >= 0.9 reads as "gap > R" (long_range: 100)
    no_lead_min_m: 75.0         # a mean beyond this reads as no lead (3 R; long_range: 300)
    range_edge_lead: ego_speed  # without a track: a lead at the range edge at ego speed (or standing)
    # the command stream to the vehicle interface
    command_rate_hz: 20.0       # plan held between solves (acc run's lockstep sets 0: tick only)
    plan_timeout_s: 1.0         # never republish a plan older than this: fallback braking
    odom_qos: sensor_data       # best effort matches any odometry publisher
    publish_log: ""             # latency measurement: commands' publication times (acc run sets it in lockstep)
    # lead-state filter (prediction: filter, the safe profile)
    lead_accel_std_mps2: 1.0    # lead acceleration std: process noise of filter and horizon
    initial_rel_speed_std_mps: 10.0
    measurement_correlation_s: 0.4   # the ensemble's error is a Gauss-Markov state (README: how it was chosen)
    white_measurement_var_m2: 0.001
    gate_nis: 25.0              # outlier gate on the normalised innovation squared
    reinit_after_rejections: 3
    delay_compensation_s: 0.5   # plan from where the command starts to act (actuator lag)
    gap_variance_floor: true    # planned gap variance never below the newest estimate's
    rel_speed_floor_window_s: 2.0   # planned relative-speed variance >= sigma^2 / (2 s)^2
    gap_not_above_reading: true # never plan from a gap above the newest fused estimate
    beyond_range_drop_s: 2.0    # drop a track after this long with only beyond-range readings
    manoeuvre_accel_std_mps2: 4.0   # IMM: the manoeuvring model's lead accel std (0 = one quiet model)
    manoeuvre_onset_per_s: 0.1  # a quiet lead starts manoeuvring at this rate (mean 10 s quiet)
    manoeuvre_end_per_s: 0.5    # a manoeuvre ends at this rate (mean 2 s)
    # profile idm (the Intelligent Driver Model baseline; s0 is stop_distance_m)
    idm_accel_mps2: 1.5
    idm_decel_mps2: 2.0
    idm_time_headway_s: 1.0
    idm_exponent: 4.0
