# Evolution strategies from es_small (the ES policy, learned_small until 24 Dec 2026) with two inputs it was not trained on: the
# UAV's own last turn rate and its teammate's offset, relative heading and last turn rate
# (env.obs_last_turn, env.obs_teammates; appended with zero weights, so the search starts from
# es_small exactly). csc train --config configs/es_small_team.yaml; docs/rl.md, "Inputs
# the clone never had".
algo: es
init: es_small
env_config: small.yaml
add_inputs:
  obs_last_turn: true
  obs_teammates: 1          # teams of 2: the one teammate
iterations: 800
pairs: 16                   # 32 members an iteration
worlds: 8                   # 256 missions an iteration, one batch of the core
sigma: 0.01
learning_rate: 0.002
layers: all
seed: 3                     # training worlds the shipped runs (seeds 0..2) never flew
torch_threads: 1
eval:
  worlds: 16                # held-out worlds 10000..10015 every 10 iterations: curve and best.zip
  first_world_seed: 10000
  every: 10
