# A demonstration of the full pipeline in a few minutes on 2 cores, with the real 60 s
# protocol: 1 run of each experiment, population 40, 20 generations = 1600 evaluations.
algorithm:
  population: 40
  generations: 20
  initial_population: seeded   # LHS + near-trim gaits: something feasible from the start
runs:
  experiments: [max_speed, min_speed]
  runs: 1
  master_seed: 20090615
evaluation:
  backend: ros
