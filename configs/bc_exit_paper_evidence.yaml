# Expert iteration at paper scale with the team's evidence in view (a probe, not shipped;
# docs/rl.md, "The team's looks in view"): configs/bc_exit_paper.yaml with one change, the
# student's observation widened by env.obs_evidence (the window of the team's summed look
# log-likelihood ratios, docs/env.md), its new inputs starting at weight 0, so round 0's student
# flies as learned_paper does.
#   csc train --config configs/bc_exit_paper_evidence.yaml
algo: bc
train_config: ppo_small.yaml  # network and observation come from init; the env section as bc_small's
env_overrides:
  env.action_mode: discrete
  env.n_discrete_actions: 5
  env.obs_window: 21
data_configs: [paper_targets.yaml]  # the student flies, and the teacher labels, the paper's world
keep_fraction: [0.25]         # a quarter of the agent-steps kept
teacher: planner-seeded:student  # the planner (world's belief) seeded by the student being trained
init: learned_paper           # the student's start: the shipped paper policy (configs/es_paper.yaml)
add_inputs:
  obs_evidence: true          # the team's looks at full size (under consensus P moves 1/N of one)
episodes: 32                  # missions in round 0 (flown by the student: init is set)
dagger_rounds: 5              # further rounds (six in all)
dagger_episodes: 32
copies: 8                     # missions flown together
epochs: 4                     # passes over all labels so far after each round
batch_size: 512
learning_rate: 0.0003         # Adam, from the student's own weights
seed: 1
torch_threads: 1
eval:                         # the student after every round, on the paper's world
  worlds: 8                   # held-out world seeds 10000..10007
  first_world_seed: 10000
