# Expert iteration on the small config with a stronger teacher (docs/rl.md, "A stronger teacher:
# the shipped learned_small"): from exit_small_r16 (the sixteen rounds of configs/bc_exit_small.yaml,
# shipped as learned_small until 25 Dec 2026), eight more rounds in which the student flies 128
# training missions and the planner of configs/small_teacher.yaml (the world's belief, three
# passes every step, reseeded every 2 steps), seeded by the student, labels every state; the
# student is refitted from its own weights on all labels of this run so far. About 45 min on one
# core, 4.3 GB. This run is shipped as exit_small_t8, it continued by eight rounds more as
# exit_small_t16, and that continued by eight more as learned_small:
#   csc train --config configs/bc_exit_small_targets.yaml --name t8
#   csc train --config configs/bc_exit_small_targets.yaml --set init=exit_small_t8 --seed 11 --name t16
#   csc train --config configs/bc_exit_small_targets.yaml --set init=exit_small_t16 --seed 21 --name t24
algo: bc
train_config: ppo_small.yaml  # network and observation come from init; the env section as bc_small's
env_overrides:
  env.action_mode: discrete
  env.n_discrete_actions: 5
  env.obs_window: 21
data_configs: [small_teacher.yaml]  # the student flies, and the teacher labels, the small world
keep_fraction: [1.0]          # every agent-step kept
teacher: planner-seeded:student  # the planner of small_teacher.yaml seeded by the student
init: exit_small_r16          # the student's start (a path or a shipped name)
episodes: 128                 # missions in round 0 (flown by the student: init is set)
dagger_rounds: 7              # further rounds (eight in all)
dagger_episodes: 128
copies: 32                    # missions flown together
epochs: 4                     # passes over all labels so far after each round
batch_size: 512
learning_rate: 0.0003         # Adam, from the student's own weights
seed: 1                       # stream of training worlds, subsampling and torch
torch_threads: 1
eval:                         # the student after every round (learning curve)
  worlds: 16                  # held-out world seeds 10000..10015 (< 2**31, never trained on)
  first_world_seed: 10000
