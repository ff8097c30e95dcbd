# BenchMARL on the paper setting (200 x 200 cells, 54 UAVs, 120 steps); see benchmarl_small.yaml.

# `csc train --algo mappo --config configs/benchmarl_paper.yaml`; every key is validated
# (train/benchmarl_run.py), unknown keys are rejected.
env_config: paper.yaml        # relative to this file
env_overrides:
  env.obs_window: 11          # 554 inputs, like configs/ppo_small.yaml
task: paper
algorithm: mappo
seed: 0
n_envs: 4                     # 4 x 54 UAVs
n_discrete_actions: 5         # turn rates for QMIX, VDN, IQL
model:
  num_cells: [128, 128]
  activation: tanh
experiment:                   # benchmarl.experiment.ExperimentConfig fields over its defaults
  # 400 iterations = 192 000 frames = 10.4 M agent-steps. Timed pinned to one core
  # (taskset -c 1, nice 5, one torch thread, load average about 1): one iteration of MAPPO
  # 1.6 s (collection 0.8 s, training 0.8 s). Measured whole runs (/usr/bin/time, same pinning,
  # load average 1.0 to 2.6): MAPPO 655 / 735 / 763 s, IPPO 845 / 897 / 906 s (seeds 0-2)
  max_n_iters: 400
  max_n_frames: null
  on_policy_collected_frames_per_batch: 480    # one 120-step mission x 4 copies
  on_policy_n_minibatch_iters: 4
  on_policy_minibatch_size: 240
  off_policy_collected_frames_per_batch: 480
  off_policy_n_optimizer_steps: 20
  off_policy_train_batch_size: 256
  off_policy_memory_size: 100000
  lr: 0.0003
  gamma: 0.99
  evaluation: true
  evaluation_interval: 19200      # every 40 iterations
  evaluation_episodes: 2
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
