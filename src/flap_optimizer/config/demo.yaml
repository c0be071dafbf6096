# A demonstration of the full pipeline with the real 60 s protocol: 1 run of each experiment,
# population 96, 150 generations = 28,800 evaluations (the paper: 6 runs of 500 x 1000), about
# 2 min on 2 cores. The seeded start (Latin hypercube + gaits near glide trim,
# flap_optimizer/core/seeding.py; scripts/demo.sh adds the gait families of `flap families`)
# gives the short search something that flies.
algorithm:
  population: 96
  generations: 150
  initial_population: seeded   # LHS + near-trim gaits: something feasible from the start
runs:
  experiments: [max_speed, min_speed]
  runs: 1
  master_seed: 20090615
evaluation:
  backend: ros
