# Full longitudinal state of the simulated aircraft, published by the sim node.
uint8 STATUS_OK=0
uint8 STATUS_INVALID=1       # a guard tripped (see reason); the simulator waits for a reset

std_msgs/Header header       # stamp: simulation time; frame_id: world frame
float64 x                    # [m] horizontal position, forward
float64 z                    # [m] altitude, up
float64 vx                   # [m/s] horizontal velocity of the reference point
float64 vz                   # [m/s] vertical velocity, up
float64 pitch                # [rad] body pitch, nose up
float64 pitch_rate           # [rad/s]
float64 airspeed             # [m/s]
float64 angle_of_attack      # [rad] of the body axis
float64[3] joint_angles      # [rad] dihedral, inner twist, outer twist (both wings mirror)
float64[3] joint_rates       # [rad/s]
float64 positive_power       # [W] instantaneous sum of max(P_j, 0) over all six joints
float64 net_power            # [W] instantaneous sum of P_j over all six joints
float64 energy               # [J] positive joint work since the last reset
uint8 status
string reason
