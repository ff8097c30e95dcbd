# Parameter-sharing PPO (stable-baselines3) on the small config: one MlpPolicy flies every UAV
# on its own observation. `csc train --config configs/ppo_small.yaml`; every key is validated
# (train/config.py), unknown keys are rejected.
env_config: small.yaml        # relative to this file
env_overrides: {}             # dotted env overrides, e.g. {"env.reward.w_detection": 0.01}
adapter: batched              # batched (train/vec_env.py, one core batch) | supersuit
n_copies: 16                  # missions stepped together: 16 x 8 UAVs = 128 SB3 envs
total_timesteps: 6000000      # agent-steps
seed: 0
checkpoint_every_steps: 500000
torch_threads: 1              # the machine has 2 shared cores
deterministic_torch: true     # same seed -> same training curve
ppo:
  learning_rate: 0.0003
  n_steps: 60                 # one 60-step mission per rollout: 7680 agent-steps
  batch_size: 1920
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
  net_arch: [64, 64]
  activation: tanh
  shared_trunk: 1             # first hidden layer shared by actor and critic (halves the 1834x64 matmul)
  reward_scale: 10.0          # per-step rewards are ~1e-3 (uncertainty drop / Phi_O(0))
eval:
  every_steps: 153600         # 20 rollouts
  worlds: 8                   # held-out world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
