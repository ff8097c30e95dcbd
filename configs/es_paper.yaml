# Evolution strategies at paper scale (csc train --config configs/es_paper.yaml): OpenAI-ES
# (Salimans et al. 2017) on the actor of ft_paper (the greedy clone bc_paper fine-tuned by PPO
# with the difference reward, configs/ppo_ft_paper.yaml), the fitness of a member its mean f2
# over the iteration's training worlds (common to all members). Reward only: no teacher. Its
# final.zip is the shipped learned_paper; see docs/rl.md, "Evolution strategies from the clone".
# A paper mission is about 11 times a small one, so an iteration flies 64 missions (10 to 13 s
# of one core) instead of the small config's 256.
algo: es
init: ft_paper            # train/checkpoints/ft_paper.zip (learned_paper before 22 Dec 2026)
env_config: paper.yaml
iterations: 450
pairs: 8                  # 16 members an iteration
worlds: 4                 # 64 missions an iteration, one batch of the core
sigma: 0.01
learning_rate: 0.002
layers: all
seed: 0
torch_threads: 1
eval:
  worlds: 8               # held-out worlds 10000..10007 every 10 iterations: curve and best.zip
  first_world_seed: 10000
  every: 10
