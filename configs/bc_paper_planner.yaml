# Behaviour cloning + DAgger of the team planner (baselines/planner.py) at paper scale: the
# candidate for train/checkpoints/learned_paper.zip. `csc train --config configs/bc_paper_planner.yaml` (the `algo`
# key picks the trainer); every key is validated (train/imitation.py, BCConfig), unknown keys
# are rejected. Training worlds come from the seed's stream (all >= 2**31).
algo: bc
train_config: ppo_small.yaml  # network (net_arch, shared_trunk, activation) and observation; relative to this file
env_overrides:                # dotted env overrides added to the training config's
  env.action_mode: discrete   # a categorical head on the planner's 5 turn rates
  env.n_discrete_actions: 5
  env.obs_window: 21          # 21 x 21 window (1050 m): the planner looks about 730 m ahead
data_configs: [paper.yaml]    # the teacher flies the paper's world (54 UAVs, 120 s)
keep_fraction: [0.25]         # a quarter of its agent-steps kept (thins out correlated steps)
teacher: planner              # policy spec of the teacher (58.7 % against greedy 55.2 at paper scale)
episodes: 64                  # teacher missions in round 0 (about 6.5 s of a core each)
dagger_rounds: 3              # rounds flown by the student, labelled by the teacher
dagger_episodes: 32           # missions per DAgger round
copies: 8                     # missions flown together
epochs: 8                     # passes over all data so far after each round
batch_size: 512
learning_rate: 0.001          # Adam
seed: 1                       # stream of training worlds, subsampling and torch
torch_threads: 1
eval:                         # the student after every round, on paper.yaml (learning curve)
  worlds: 8                   # held-out world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
