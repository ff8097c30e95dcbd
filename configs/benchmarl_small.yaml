# BenchMARL (MAPPO by default; --algo ippo, masac, ...) on the small config: one shared actor for
# every UAV on its own observation; MAPPO's critic reads the env's global state.
# `csc train --algo mappo --config configs/benchmarl_small.yaml`; every key is validated
# (train/benchmarl_run.py), unknown keys are rejected.
env_config: small.yaml        # relative to this file
env_overrides:
  env.obs_window: 11          # 554 inputs, like configs/ppo_small.yaml
task: small                   # the task's name in BenchMARL's folders and logs
algorithm: mappo
seed: 0
n_envs: 16                    # missions stepped together (CSCTorchRLEnv): 16 x 8 UAVs
n_discrete_actions: 5         # turn rates for QMIX, VDN, IQL
model:
  num_cells: [128, 128]
  activation: tanh
experiment:                   # benchmarl.experiment.ExperimentConfig fields over its defaults
  max_n_iters: 100
  max_n_frames: null
  on_policy_collected_frames_per_batch: 1920   # 2 missions of 60 steps x 16 copies
  on_policy_n_minibatch_iters: 4
  on_policy_minibatch_size: 480
  off_policy_collected_frames_per_batch: 960
  off_policy_n_optimizer_steps: 20
  off_policy_train_batch_size: 256
  off_policy_memory_size: 100000
  lr: 0.0003
  gamma: 0.99
  evaluation: true
  evaluation_interval: 19200      # every 10 iterations
  evaluation_episodes: 8
  loggers: [csv, tensorboard]
  checkpoint_interval: 19200
  checkpoint_at_end: true
  keep_checkpoints_num: 3
eval:                         # held-out learning curve at each BenchMARL evaluation:
  worlds: 8                   # world seeds first_world_seed .. + worlds - 1 (0: none),
  first_world_seed: 10000     # flown by the mission runner -> <run>/evaluations.csv
algorithms:
  mappo: {entropy_coef: 0.0, lmbda: 0.95}
  ippo: {entropy_coef: 0.0, lmbda: 0.95}
