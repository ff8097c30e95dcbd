bc:
  source_dir: /work/runs/exitp
  algo: bc
  train_config: /work/main/configs/ppo_small.yaml
  env_overrides:
    env.action_mode: discrete
    env.n_discrete_actions: 5
    env.obs_window: 21
  data_configs:
  - paper_targets.yaml
  keep_fraction:
  - 0.25
  teacher: planner-seeded:student
  init: learned_paper
  widen_actions: null
  widen_layers:
  - 256
  - 256
  episodes: 32
  dagger_rounds: 3
  dagger_episodes: 32
  copies: 8
  epochs: 4
  batch_size: 512
  learning_rate: 0.0003
  seed: 1
  torch_threads: 1
  chunk: 1
  eval:
    worlds: 8
    first_world_seed: 10000
    config: null
