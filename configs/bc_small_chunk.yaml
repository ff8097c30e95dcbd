# configs/bc_small.yaml with action chunking (`chunk: 4`): the student predicts the planner's
# next 4 planned turn rates and flies the temporal ensemble of its predictions (docs/rl.md,
# "Action chunking"). `csc train --config configs/bc_small_chunk.yaml --seed 1`; measured at
# 69.9 and 70.1 on worlds 0..29 (seeds 1, 2) against the shipped next-action clone's 70.4, so
# the shipped learned_small stays the clone of configs/bc_small.yaml.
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
chunk: 4                      # action chunking: the planner's next 4 planned turn rates, flown as a temporal ensemble
eval:                         # the student after every round (learning curve)
  worlds: 8                   # held-out world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
