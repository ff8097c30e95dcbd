# Reward-only PPO at paper scale with a curriculum over team size: configs/ppo_scratch_paper.yaml
# (difference reward, no teacher data, no clone weights) whose first 35 % of agent-steps fly the
# paper's world with fewer UAVs per sub-area: a third of the paper's 54, then half, then all 54.
# Every stage keeps 216 SB3 envs (n_copies x UAVs), the observation (size-independent) and the
# held-out evaluation on the paper setting itself. `csc train --config configs/ppo_curriculum_paper.yaml`.
env_config: paper.yaml        # relative to this file
env_overrides:
  env.obs_window: 11          # 554 inputs, as in ppo_small.yaml
  env.reward.credit: difference
adapter: batched
n_copies: 4                   # missions stepped together: 4 x 54 UAVs = 216 SB3 envs
total_timesteps: 6220800      # agent-steps (240 rollouts of one 120-step mission x 4 copies): a 12.4 M run peaked here
seed: 0
checkpoint_every_steps: 622080
torch_threads: 1
deterministic_torch: true
ppo:
  learning_rate: 0.0003
  lr_schedule: linear
  n_steps: 120                # one 120-step mission per rollout: 25920 agent-steps
  batch_size: 6480
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: null
  normalize_advantage: true
  log_std_init: -0.5
  net_arch: [128, 128]
  activation: tanh
  shared_trunk: 1
  reward_scale: 100.0         # a UAV's difference reward is about 1/N_t of its team's drop
eval:
  every_steps: 622080         # 24 rollouts
  worlds: 4                   # held-out paper world seeds 10000..10003 (< 2**31, never trained on)
  first_world_seed: 10000
curriculum:                   # stages before the paper's own teams, each until a fraction of the run
  - until: 0.15               # 933 120 agent-steps (36 rollouts)
    env_overrides:
      mission.design.team_sizes: [5, 5, 5, 3]    # 18 UAVs
    n_copies: 12              # 12 x 18 = 216 SB3 envs, as 4 x 54
  - until: 0.35               # to 2 177 280 agent-steps (84 rollouts)
    env_overrides:
      mission.design.team_sizes: [8, 7, 8, 4]    # 27 UAVs
    n_copies: 8               # 8 x 27 = 216
