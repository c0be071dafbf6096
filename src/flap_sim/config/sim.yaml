# Parameters of the sim node (flap_sim/core/sim_config.py holds the same defaults and ranges).
# Rates are in simulated time; angles in radians, times in seconds.
sim:
  ros__parameters:
    mode: realtime              # realtime | fast | lockstep
    real_time_factor: 1.0       # realtime mode: sim seconds per wall second [0.01, 100]
    publish_state: true         # false: pure evaluator (no odom/joint_states/flight_state/clock)
    publish_clock: true         # publish /clock (the node drives sim time)
    dt_s: 0.005                 # RK4 step [1e-5, 1e-2] (read-only; docs/benchmarks.md)
    initial_speed_mps: 11.0     # reset speed [3, 40]
    aircraft_file: ''           # aircraft YAML; '' = built-in defaults (read-only)
    state_rate_hz: 100.0        # odom, joint_states, flight_state [1, 1000]
    clock_rate_hz: 100.0        # /clock [1, 1000]
    update_rate_hz: 100.0       # realtime mode wall-clock tick [1, 1000]
    fast_chunk_steps: 40        # fast/lockstep: steps per tick (0.2 s), callbacks between [1, 1e5]
    max_steps_per_update: 400   # realtime mode catch-up cap per tick (2 s) [1, 1e6]
    max_command_age_s: 1.0      # joint_command header.stamp may be this far in the past [0, 3600]
    max_command_horizon_s: 3600.0  # last point at most this far ahead [0.01, 86400]
    max_trajectory_points: 200000  # knots in one command and in the buffer [1, 1e6]
    stop_time_s: 0.2            # past the last point: decelerate to rest over this time
    splice_blend_s: 0.1         # a command not continuing the motion joins it over this [0, 1] s
    pause_at_s: -1.0            # the flight pauses itself on reaching this sim time (-1: never)
    max_joint_rate_radps: 200.0     # commanded and interpolated |qd| bound
    max_joint_accel_radps2: 100000.0  # commanded and interpolated |qdd| bound
    dihedral_limit_rad: 0.7853981633974483  # +-45 deg (design box envelope)
    twist_limit_rad: 1.1780972450961724     # +-67.5 deg (offset 22.5 + amplitude 45)
    evaluation_chunk: 128       # evaluate action: individuals per evaluate_batch call (feedback,
                                # cancel and timeout between chunks; 16 lanes per kernel call)
    evaluation_timeout_s: 600.0 # evaluate action: per-goal wall-clock limit
    evaluation_threads: 1       # evaluate_batch threads (0 = all cores)
    max_individuals: 100000     # evaluate action: individuals per goal
    warn_throttle_s: 1.0        # bad-input warnings at most this often per input
    frame_id: world             # odom/flight_state frame: x forward, y left, z up
    child_frame_id: base_link   # body frame: x forward (nose), y left, z up
