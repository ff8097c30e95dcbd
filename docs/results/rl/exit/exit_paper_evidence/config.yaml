bc:
  source_dir: /work/main/configs
  algo: bc
  train_config: ppo_small.yaml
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
  widen_layers: null
  add_inputs:
    obs_evidence: true
  episodes: 32
  dagger_rounds: 5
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
