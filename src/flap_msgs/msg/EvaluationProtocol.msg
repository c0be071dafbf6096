# Settings of one fitness evaluation; the defaults are the protocol of the project.
float64 duration 60.0        # [s] simulated flight
float64 window 20.0          # [s] measured at the end, rounded down to whole wingbeats
float64 dt 0.005             # [s] RK4 step (docs/benchmarks.md: the convergence study)
float64 initial_speed 11.0   # [m/s] level start at the glide-trim attitude
float64 altitude_band 1.0    # [m] level-flight band over the window
