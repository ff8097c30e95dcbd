bc:
  source_dir: /work/main/configs
  algo: bc
  train_config: ppo_small.yaml
  env_overrides:
    env.action_mode: discrete
    env.n_discrete_actions: 5
    env.obs_window: 21
  data_configs:
  - small_teacher.yaml
  keep_fraction:
  - 1.0
  teacher: planner-seeded:student
  init: learned_small
  widen_actions: null
  widen_layers: null
  add_inputs: {}
  episodes: 128
  dagger_rounds: 7
  dagger_episodes: 128
  copies: 32
  epochs: 4
  batch_size: 512
  learning_rate: 0.0003
  seed: 31
  torch_threads: 1
  chunk: 1
  eval:
    worlds: 16
    first_world_seed: 10000
    config: null
