# The paper's protocol (Doncieux et al., section IV and appendix): NSGA-II, population 500,
# 1000 generations, 3 independent runs of each experiment (max speed / min speed, each against
# min power), SBX eta_c 10, polynomial mutation eta_m 15 with rate 0.1 per gene.
# crossover_prob 0.5: not in the paper; sferes2's NSGA-II example (the authors' framework)
# ships cross_rate 0.5 together with exactly the paper's other four numbers.
# Cost: 2 x 3 x 500 x 1000 = 3e6 evaluations of 60 s flights.
algorithm:
  population: 500
  generations: 1000
  crossover_prob: 0.5
  crossover_eta: 10.0
  mutation_eta: 15.0
  mutation_prob_var: 0.1
  initial_population: random
protocol:
  duration_s: 60.0
  window_s: 20.0
  dt_s: 0.005
  initial_speed_mps: 11.0
  altitude_band_m: 1.0
runs:
  experiments: [max_speed, min_speed]
  runs: 3
  master_seed: 20090615
evaluation:
  backend: ros
  instances: 0        # 0 = one sim instance per CPU core
  chunk_size: 0       # 0 = one chunk per instance, whole blocks of 16 lanes
  goal_timeout_s: 600.0
  retries: 3
  server_wait_s: 10.0  # running instances (--instances-namespaces) not found by then: error
hypervolume:          # fixed reference, HV normalized to [0, 1] (see core/hypervolume.py)
  speed_min_mps: 0.0
  speed_max_mps: 40.0
  power_ref_w: 500.0
aircraft: null        # built-in aircraft of docs/physics.md
