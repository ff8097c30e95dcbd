# PPO fine-tuning of the shipped paper clone (train/checkpoints/bc_paper.zip, a behaviour
# clone of greedy) at paper scale with the team reward (every UAV is paid its team's whole
# uncertainty drop): the ablation of configs/ppo_ft_paper.yaml (difference reward), otherwise the same.
# `csc train --config configs/ppo_ft_paper_team.yaml`; every key is validated (train/config.py).
env_config: paper.yaml        # relative to this file
env_overrides:                # the clone's observation and action space (configs/bc_paper.yaml)
  env.action_mode: discrete
  env.n_discrete_actions: 5
  env.obs_window: 21
  env.reward.credit: team
adapter: batched
n_copies: 4                   # 4 x 54 UAVs = 216 SB3 envs
total_timesteps: 7464960      # agent-steps: 288 rollouts of one 120-step mission x 4 copies
seed: 0
checkpoint_every_steps: 933120
torch_threads: 1
deterministic_torch: true
ppo:
  learning_rate: 0.0001       # a third of the from-scratch rate: start from a good policy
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
  log_std_init: -0.5          # unused by the discrete head
  net_arch: [128, 128]        # the clone's network (configs/ppo_small.yaml)
  activation: tanh
  shared_trunk: 1
  reward_scale: 10.0          # as configs/ppo_paper.yaml
finetune:
  checkpoint: bc_paper        # the greedy clone (configs/bc_paper.yaml), shipped in train/checkpoints/; or a path relative to this file
  critic_warmup_updates: 16   # 16 rollouts (414 720 agent-steps) fit the untrained critic first
  kl_coef: 0.5                # weight of KL(clone || policy) after the warm-up ...
  kl_anneal_fraction: 0.5     # ... falling linearly to 0 at half the run
eval:
  every_steps: 622080         # 24 rollouts
  worlds: 8                   # held-out paper world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
