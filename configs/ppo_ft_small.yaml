# PPO fine-tuning of the shipped small clone (train/checkpoints/bc_small.zip, a behaviour clone
# of the team planner by configs/bc_small.yaml) on the small config (40 x 40 cells, 8 UAVs, 60
# steps), with the difference reward: each UAV is paid its team's uncertainty drop minus the drop
# without its own looks. `csc train --config configs/ppo_ft_small.yaml`; every key is validated.
env_config: small.yaml        # relative to this file
env_overrides:                # the clone's observation and action space (configs/bc_small.yaml)
  env.action_mode: discrete
  env.n_discrete_actions: 5
  env.obs_window: 21
  env.reward.credit: difference
adapter: batched
n_copies: 32                  # 32 x 8 UAVs = 256 SB3 envs
total_timesteps: 2949120      # agent-steps: 192 rollouts of one 60-step mission x 32 copies
seed: 0
checkpoint_every_steps: 737280
torch_threads: 1
deterministic_torch: true
ppo:
  learning_rate: 0.0001       # a third of the from-scratch rate: start from a good policy
  lr_schedule: linear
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
  log_std_init: -0.5          # unused by the discrete head
  net_arch: [128, 128]        # the clone's network (configs/ppo_small.yaml)
  activation: tanh
  shared_trunk: 1
  reward_scale: 100.0         # a UAV's difference reward is about 1/N_t of its team's drop
                              # (consensus), so 10x the team run's scale keeps returns near 1
finetune:
  checkpoint: bc_small        # the planner clone (configs/bc_small.yaml), shipped in train/checkpoints/; or a path relative to this file
  critic_warmup_updates: 16   # 16 rollouts (245 760 agent-steps) fit the untrained critic first
  kl_coef: 0.5                # weight of KL(clone || policy) after the warm-up ...
  kl_anneal_fraction: 0.5     # ... falling linearly to 0 at half the run
eval:
  every_steps: 245760         # 16 rollouts
  worlds: 8                   # held-out world seeds 10000..10007 (< 2**31, never trained on)
  first_world_seed: 10000
