# One NSGA-II generation, recorded by the optimizer into the run's bag.
uint32 generation            # 1-based
string experiment            # max_speed | min_speed
uint32 run                   # run index within the experiment
uint64 evaluations           # cumulative evaluations
float64[] genes              # population, row-major N x 8 (WingKinematics field order, SI)
float64[] speed              # [m/s] per individual
float64[] power              # [W] per individual
float64[] violation          # per individual, 0 = feasible
float64 hypervolume          # of the feasible front, fixed reference point (see run metadata)
