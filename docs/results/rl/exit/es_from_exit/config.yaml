es:
  source_dir: /work/main/configs
  algo: es
  init: learned_small
  env_config: small.yaml
  env_overrides: {}
  iterations: 400
  pairs: 16
  worlds: 8
  sigma: 0.01
  learning_rate: 0.002
  lr_schedule: constant
  layers: all
  seed: 4
  torch_threads: 1
  eval:
    worlds: 16
    first_world_seed: 10000
    every: 10
  add_inputs: {}
