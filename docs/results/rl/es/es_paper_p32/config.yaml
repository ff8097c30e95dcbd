es:
  source_dir: /work/main/configs
  algo: es
  init: learned_paper
  env_config: paper.yaml
  env_overrides: {}
  iterations: 80
  pairs: 32
  worlds: 4
  sigma: 0.01
  learning_rate: 0.001
  lr_schedule: constant
  layers: all
  seed: 3
  torch_threads: 1
  eval:
    worlds: 8
    first_world_seed: 10000
    every: 10
  add_inputs: {}
