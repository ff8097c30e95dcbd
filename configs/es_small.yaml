# Evolution strategies on the small config (csc train --config configs/es_small.yaml): OpenAI-ES
# (Salimans et al. 2017) on the actor of the planner's clone, the fitness of a member its mean f2
# over the iteration's training worlds (common to all members). Reward only: no teacher. See
# docs/rl.md, "Evolution strategies from the clone". Its result is train/checkpoints/es_small.zip
# (learned_small until 24 Dec 2026), the start of configs/bc_exit_small.yaml.
algo: es
init: bc_small            # the planner's clone (csc train --config configs/bc_small.yaml)
env_config: small.yaml
iterations: 1200
pairs: 16                 # 32 members an iteration
worlds: 8                 # 256 missions an iteration, one batch of the core
sigma: 0.01
learning_rate: 0.002
layers: all
seed: 0
torch_threads: 1
eval:
  worlds: 16              # held-out worlds 10000..10015 every 10 iterations: curve and best.zip
  first_world_seed: 10000
  every: 10
