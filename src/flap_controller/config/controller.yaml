# Parameters of the controller node (flap_controller/core/config.py ControllerConfig holds the
# same defaults and the allowed ranges). SI units; degrees only in *_deg names.
controller:
  ros__parameters:
    model_path: ''              # model.yaml from `flap analyze` (required)
    initial_speed_mps: 11.0     # gait flown before any /desired_speed (clamped to the domain)
    zero_threshold_deg: 2.0     # |dihedral| band in which a switch may start [0, 10]
    min_hold_s: 0.05            # shortest wing hold during a switch (0, 1]
    sample_dt_s: 0.005          # spacing of streamed trajectory points [0.001, 0.05]
    horizon_s: 0.5              # each trajectory reaches this far past the latest sim time
    publish_period_s: 0.05      # wall-clock re-send period [0.005, 1]
    refill_lead_s: 0.25         # re-send when sim time is this close to the end of coverage
    command_lead_s: 0.05        # earliest effect of a command after the latest sim time
    clock_wait_s: 0.5           # use_sim_time: wall wait for the first /clock before streaming
    stream_from_states: false   # chunks start only where a flight_state is read (always in phugoid mode)
    six_joints: false           # command left_*/right_* joints instead of the 3 symmetric ones
    closed_loop: false          # PI correction of the model input speed
    kp: 0.0                     # PI proportional gain [0, 10] (slow integral: docs/design.md)
    ki: 0.02                    # PI integral gain, 1/s [0, 10]
    max_correction_mps: 5.0     # |correction| bound (anti-windup clamps the integral too)
    closed_loop_wingbeats: 40   # wingbeats per measurement and between corrections [1, 100]
    closed_loop_deadband_mps: 0.3   # smaller model-speed changes do not trigger a switch
    speed_source: flight_state  # flight_state (FlightState vx) | odom (twist.linear.x)
    ramp_step_mps: 0.0          # > 0: reach a far speed in steps this big (0: jump, as the paper) [0, 50]
    ramp_dwell_s: 2.0           # flying time of each intermediate gait [0, 60] s
    closed_loop_mode: speed_pi  # speed_pi (PI on the model speed) | phugoid (wingbeat LQR loop)
    phugoid_max_amplitude_rad: 0.04  # phugoid: bound on the dihedral amplitude change [0, 0.2] rad
    phugoid_max_twist_rad: 0.15  # phugoid: bound on the twist offsets' change [0, 0.2] rad
    phugoid_energy_share: 0.7   # phugoid: altitude held = start + share (V^2 - v^2) / 2g [0, 1]
    phugoid_energy_speed_mps: 17.0  # phugoid: V, the speed that holds the start altitude (0, 100] m/s
    phugoid_input_tolerance_rad: 0.01  # phugoid: Bryson size of the inputs (0, 0.2] rad
    phugoid_stage_mps: 3.75     # phugoid: reach a far speed through stages this far apart (0: at once) [0, 50]
    phugoid_stage_tolerance: 0.15 # phugoid: next stage once a wingbeat's mean speed is this close (fraction) [0, 1]
    phugoid_stage_max_s: 2.0    # phugoid: ... or after this long on the stage [0, 60] s
    warn_throttle_s: 2.0        # repeated bad-input warnings at most this often
