# Behaviour cloning + DAgger of the team planner (baselines/planner.py, docs/greedy.md) on the
# small config: the shipped train/checkpoints/bc_small.zip (the start of es_small.yaml), by
# `csc train --config configs/bc_small.yaml` (the `algo` key picks the trainer); every key is
# validated (train/imitation.py, BCConfig), unknown keys are rejected. Training worlds come
# from the seed's stream (all >= 2**31).
algo: bc
train_config: ppo_small.yaml  # network (net_arch, shared_trunk, activation) and observation; relative to this file
env_overrides:                # dotted env overrides added to the training config's
  env.action_mode: discrete   # a categorical head on the planner's 5 turn rates
  env.n_discrete_actions: 5
  env.obs_window: 21          # 21 x 21 window (1050 m)
data_configs: []              # env configs the teacher flies (default: the training config's, small.yaml)
keep_fraction: []             # per data config, fraction of agent-steps kept (default 1)
teacher: planner              # policy spec of the teacher (greedy only ties the lawnmower here)
episodes: 256                 # teacher missions in round 0
dagger_rounds: 3              # rounds flown by the student, labelled by the teacher
dagger_episodes: 128          # missions per DAgger round
copies: 32                    # missions flown together
epochs: 8                     # passes over all data so far after each round
batch_size: 512
learning_rate: 0.001          # Adam
seed: 1                       # stream of training worlds, subsampling and torch
torch_threads: 1
eval:                         # the student after every round (learning curve)
  worlds: 8                   # held-out world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
