# RLlib multi-agent PPO (new API stack) on the small config: one module "shared" flies every
# UAV on its own observation. `csc train --algo rllib-ppo --config configs/rllib_small.yaml`
# (local Ray) or with `--address HOST:6379` to join a Ray cluster. Every key is validated
# (train/rllib_run.py).
env_config: small.yaml        # relative to this file
env_overrides:
  env.obs_window: 11          # 554 inputs, like configs/ppo_small.yaml
seed: 0
max_iters: 20
num_env_runners: 2            # env-runner actors (Ray workers); 0: sample in the driver
num_envs_per_env_runner: 1
checkpoint_every_iters: 10
ppo:
  lr: 0.0003
  gamma: 0.99
  lambda_: 0.95
  train_batch_size: 1920      # agent-steps per update: 4 missions of 60 steps x 8 UAVs
  minibatch_size: 480
  num_epochs: 4
  clip_param: 0.2
  entropy_coeff: 0.0
  vf_loss_coeff: 1.0
  fcnet_hiddens: [128, 128]
  fcnet_activation: tanh
