# The small world (configs/small.yaml) with the team planner as expert iteration's teacher in
# configs/bc_exit_small_targets.yaml: the world's belief (planner_belief: targets, docs/greedy.md,
# "What a look is expected to show"), three local-search passes at every step instead of one
# every second step, and the seed policy flown forward again every 2 steps instead of 4.
# Seeded by the shipped exit_small_r16 it removes 74.3 % on worlds 1000..1007 (the student 73.4).
#   csc evaluate --config small_teacher --policies planner-seeded:ppo:exit_small_r16 --worlds 8 --first-world 1000
base: small.yaml
controller:
  planner_belief: targets
  planner_sweeps: 3
  planner_sweep_every: 1
  planner_reseed: 2
