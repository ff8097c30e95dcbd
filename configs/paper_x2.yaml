# The paper's world and design with twice the UAVs in every team (108 instead of 54): the scale
# transfer of policies trained on configs/paper.yaml (docs/rl.md, "Scale transfer"). Region,
# grid and altitude are the paper's, so `learned` and `learned-scratch` resolve to the paper's
# policies; results are reported per UAV as well.
base: paper.yaml
mission:
  design:
    team_sizes: [32, 28, 30, 18]  # 2 x the Table 4 point's [16, 14, 15, 9]
