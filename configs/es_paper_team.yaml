# Evolution strategies from the shipped learned_paper with inputs it was not trained on: the
# UAV's own last turn rate and its 4 nearest teammates' offsets, relative headings and last turn
# rates (env.obs_last_turn, env.obs_teammates; appended with zero weights, so the search starts
# from learned_paper exactly). csc train --config configs/es_paper_team.yaml; docs/rl.md,
# "Inputs the clone never had".
algo: es
init: learned_paper
env_config: paper.yaml
add_inputs:
  obs_last_turn: true
  obs_teammates: 4          # the 4 nearest of 8 to 15 teammates
iterations: 250
pairs: 8                    # 16 members an iteration
worlds: 4                   # 64 missions an iteration, one batch of the core
sigma: 0.01
learning_rate: 0.002
layers: all
seed: 3                     # training worlds the shipped runs (seeds 0..2) never flew
torch_threads: 1
eval:
  worlds: 8                 # held-out worlds 10000..10007 every 10 iterations: curve and best.zip
  first_world_seed: 10000
  every: 10
