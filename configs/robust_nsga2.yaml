# Robust segregation (docs/optimize.md, "Robust segregation"): the paper's NSGA-II budget
# (population 50, 30 generations, crossover 0.8, mutation 0.2) on the paper's world, with
# adaptive replication instead of one world per design. Every design starts on the first
# initial_worlds of one common world list (world_seed + 0, 1, ...: common random numbers) and
# gets worlds_step more, up to seeds_per_individual, only while it is on the current front or
# its place there is in doubt against a rival (csc_env/optimize/replication.py), at most
# race_budget worlds per generation, the front's first: at most 2 x 1500 + 40 x 30 = 4200
# missions, against 15 000 for 10 worlds each.
base: paper_nsga2.yaml
optimizer:
  population: 50
  generations: 30
  crossover_prob: 0.8
  mutation_prob: 0.2
  replication: adaptive
  seeds_per_individual: 10  # the cap: most worlds a design gets (world_seed + 0 .. 9)
  initial_worlds: 2         # worlds every design starts on
  worlds_step: 2            # worlds added to a doubtful design per round
  race_budget: 40           # most worlds the race adds per generation (the current front first, then fewest worlds)
  race_z: 2.0               # a paired f2 difference (or a constraint) is clear at 2 standard errors
  race_sd_floor: 0.03       # least per-world sd of a paired f2 difference assumed (2 worlds lie; measured 0.03-0.04)
  world_correction: true    # judge f2 net of how easy each common world is (designs with 2 and 10 worlds on one scale)
  constraint_correction: true  # and g1, g2 likewise (the race's feasibility too): 6 NSGA-II seeds, docs/optimize.md
  objective: mean           # f2 NSGA-II sees: mean | quantile (objective_quantile) | mean_minus_se (objective_k)
  constraint: mean          # g1, g2: mean (the paper) | share (met on constraint_share of the worlds)
  reeval_seeds: 30          # fresh worlds re-flown by every front design after the search
  seed: 1
  policy: gradient
