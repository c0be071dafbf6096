# A demonstration of the full pipeline in about five minutes of optimization on 2 cores, with the
# real 60 s protocol: 1 run of each experiment, population 96, 50 generations = 9600 evaluations
# (the paper: 6 runs of 500 x 1000). The seeded start (Latin hypercube + gaits near glide trim,
# documented in flap_optimizer/core/seeding.py) gives the short search something that flies.
algorithm:
  population: 96
  generations: 50
  initial_population: seeded   # LHS + near-trim gaits: something feasible from the start
runs:
  experiments: [max_speed, min_speed]
  runs: 1
  master_seed: 20090615
evaluation:
  backend: ros
