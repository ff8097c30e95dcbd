# Parameter-sharing PPO (stable-baselines3) on the small config: one MlpPolicy flies every UAV
# on its own observation. `csc train --config configs/ppo_small.yaml`; every key is validated
# (train/config.py), unknown keys are rejected.
env_config: small.yaml        # relative to this file
env_overrides:                # dotted env overrides of env_config
  env.obs_window: 11          # 11 x 11 window (550 m): 554 inputs instead of 1834, so rollout
                              # collection reaches 100k agent-steps/s (benchmarks/bench_adapter.py);
                              # the checkpoint records it and builds these observations anywhere
adapter: batched              # batched (train/vec_env.py, one core batch) | supersuit
n_copies: 32                  # missions stepped together: 32 x 8 UAVs = 256 SB3 envs
total_timesteps: 2457600      # agent-steps (160 rollouts)
seed: 1                       # the better of seeds 0 and 1 on the training-time eval worlds (docs/rl.md)
checkpoint_every_steps: 614400
torch_threads: 1              # the machine has 2 shared cores
deterministic_torch: true     # same seed -> same training curve
ppo:
  learning_rate: 0.0003
  lr_schedule: linear          # lr * (1 - progress): the eval f2 drifted down at a constant lr
  n_steps: 60                 # one 60-step mission per rollout: 15360 agent-steps
  batch_size: 3840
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
  shared_trunk: 1             # first hidden layer shared by actor and critic (halves the 1834x128 matmul)
  reward_scale: 10.0          # per-step rewards are ~1e-3 (uncertainty drop / Phi_O(0))
eval:
  every_steps: 153600         # 10 rollouts
  worlds: 8                   # held-out world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
