# A tiny NSGA-II budget for tests and quick looks: the small world (configs/small.yaml: 2 x 2 km,
# 40 x 40 cells, 60 s) with population 8 and 3 generations. One mission takes a few ms.
base: small.yaml
optimizer:
  population: 8
  generations: 3
  crossover_prob: 0.8
  mutation_prob: 0.2
  seeds_per_individual: 2   # common random numbers: every individual flies worlds 0 and 1
  reeval_seeds: 4           # non-dominated designs re-flown on worlds 2..5
  seed: 1
  policy: gradient
