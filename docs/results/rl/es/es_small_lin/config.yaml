es:
  algo: es
  init: bc_small
  env_config: small.yaml
  env_overrides: {}
  iterations: 1200
  pairs: 16
  worlds: 8
  sigma: 0.01
  learning_rate: 0.003
  lr_schedule: linear
  layers: all
  seed: 0
  torch_threads: 1
  eval:
    worlds: 16
    first_world_seed: 10000
    every: 10
  source_dir: /work/main/configs
