# Parameter-sharing PPO (stable-baselines3) from the reward alone on the paper setting (200 x 200
# cells, 54 UAVs, 120 steps) with the difference reward (docs/env.md): each UAV is paid its team's
# uncertainty drop minus the drop without its own looks, not the whole team's drop (ppo_paper.yaml,
# the team-credit ablation). No teacher data and no clone weights: the candidate for
# `learned-scratch`. `csc train --config configs/ppo_scratch_paper.yaml`; every key is validated.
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
