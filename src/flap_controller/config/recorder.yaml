# Parameters of the recorder node (flap_controller/core/config.py RecorderConfig).
recorder:
  ros__parameters:
    output: ''                  # bag directory to create (required, must not exist)
    topics: ['/flight_state', '/odom', '/desired_speed', '/active_kinematics', '/model_speed']
    split_period_s: 5.0         # close + index the MCAP file this often (SIGKILL loses <= this)
    discovery_period_s: 0.2     # graph scan period for the recorded topics' types
