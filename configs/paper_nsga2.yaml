# The paper's NSGA-II run (sec. 4): population 50, 30 generations, crossover 0.8, mutation 0.2,
# over the Table 2 bounds, on the paper's world (configs/paper.yaml).
base: paper.yaml
optimizer:
  population: 50
  generations: 30
  crossover_prob: 0.8
  mutation_prob: 0.2
  replication: fixed        # every design on all seeds_per_individual worlds (configs/robust_nsga2.yaml: adaptive)
  seeds_per_individual: 1   # world seeds per individual (common random numbers); the mean is the objective
  reeval_seeds: 10          # world seeds for re-evaluating the non-dominated designs
  reeval_offset: null       # they start at world_seed + reeval_offset (null: right after the search worlds)
  seed: 1
  policy: gradient          # inner controller: gradient | lawnmower | random | ppo:PATH.zip
