es:
  source_dir: /work/main/configs
  algo: es
  init: learned_small
  env_config: small.yaml
  env_overrides: {}
  iterations: 150
  pairs: 128
  worlds: 8
  sigma: 0.01
  learning_rate: 0.001
  lr_schedule: constant
  layers: all
  seed: 3
  torch_threads: 1
  eval:
    worlds: 16
    first_world_seed: 10000
    every: 10
  add_inputs: {}
