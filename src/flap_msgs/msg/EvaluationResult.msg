# Outcome of one evaluation of a WingKinematics under an EvaluationProtocol.
uint8 STATUS_OK=0            # flew level through the window
uint8 STATUS_NOT_LEVEL=1     # flew the protocol but left the altitude band
uint8 STATUS_INVALID=2       # a guard ended the run early (see reason)

float64 speed                # [m/s] mean horizontal speed over the window
float64 power                # [W] mean positive joint power over the window
float64 net_power            # [W] mean net joint power over the window
float64 altitude_change      # [m] z(window end) - z(window start)
float64 altitude_band        # [m] max |z - z(window start)| over the window
float64 window               # [s] measured window (whole wingbeats)
float64 violation            # graded constraint violation, 0 when level (>= 0)
uint8 status
string reason
float64 sim_time             # [s] simulated time
float64 wall_time            # [s] wall time spent
