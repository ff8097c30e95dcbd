# The paper's world (configs/paper.yaml) with the team planner's world belief: it weighs a look's
# outcomes by the world's own draw of its prior.n_targets targets, updated by the team's looks,
# instead of the map's own P (docs/greedy.md, "What a look is expected to show"). At paper scale
# it removes 60.3 % on worlds 0..29 against 58.7 with the map's belief, and sights fewer targets.
#   csc evaluate --config paper_targets --policies planner --worlds 30
base: paper.yaml
controller:
  planner_belief: targets
