# Expert iteration on the small config: the shipped train/checkpoints/learned_small.zip, by
# `csc train --config configs/bc_exit_small.yaml` (60 min on one core, 7.8 GB of memory;
# docs/rl.md, "Expert iteration"). From es_small (the ES policy) with its hidden layers widened
# to 256 units, every round the student flies training missions,
# the team planner seeded by the student itself (planner-seeded: its search starts from the
# student flown forward on an imagined copy of the mission, and again every
# controller.planner_reseed = 4 steps) labels every state, and the student is refitted from its
# own weights on all labels so far. Validated like every bc config (BCConfig).
algo: bc
train_config: ppo_small.yaml  # the env config flown (small.yaml); the network and observation come from init
env_overrides:                # the same as bc_small.yaml: the clone's head and window
  env.action_mode: discrete
  env.n_discrete_actions: 5
  env.obs_window: 21
teacher: planner-seeded:student  # the planner seeded by the student being trained
init: es_small                # the student's start: the ES policy, configs/es_small.yaml (a path or a shipped name)
widen_layers: [256, 256]      # its [128, 128] hidden layers widened first (new units read with weight 0: it flies as before)
episodes: 128                 # missions in round 0 (flown by the student: init is set)
dagger_rounds: 15             # further rounds, each flown by the student and labelled by the teacher (sixteen in all)
dagger_episodes: 128          # missions per further round
copies: 32                    # missions flown together
epochs: 4                     # passes over all labels so far after each round
batch_size: 512
learning_rate: 0.0003         # Adam, from the student's own weights
seed: 1                       # stream of training worlds, subsampling and torch
torch_threads: 1
eval:                         # the student after every round (learning curve)
  worlds: 16                  # held-out world seeds 10000..10015 (< 2**31, never trained on)
  first_world_seed: 10000
