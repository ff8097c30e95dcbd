# A small, fast world for training, tests and quick looks: 2 x 2 km, 40 x 40 cells, 8 UAVs,
# 60 s. Same model as the paper; sizes, speeds and altitude scaled down so one mission takes
# milliseconds. With the gradient controller it removes about 51 % of the uncertainty
# segregated and 37 % without (6 worlds, altitude 300 m).
base: paper.yaml
region:
  width_m: 2000.0
  height_m: 2000.0
prior:
  n_bumps: 2              # fewer, narrower bumps for the smaller region
  sigma_min_m: 400.0
  sigma_max_m: 600.0
  n_targets: 16
uav:
  altitude_m: 300.0       # R_s = 300 tan(0.4) = 127 m (2.5 cells)
mission:
  duration_s: 60.0
  design:
    n_cx: 24
    n_cy: 20
    team_sizes: [2, 2, 2, 2]
    psi0_deg: 30.0
    speed_m_s: 25.0
bounds:
  n_cx: [8, 32]
  n_cy: [8, 32]
  team_size: [1, 4]
  psi0_deg: [0.0, 90.0]
  speed_m_s: [15.0, 30.0]
controller:               # the team planner as tuned here (docs/greedy.md): whole-mission plans, blocks
  planner_blocks: [8, 4, 2]   # of 8, 4 and 2 steps, a search every step (paper.yaml cuts these for speed)
  planner_horizon: 0
  planner_sweep_every: 1
optimizer:
  population: 8
  generations: 3
  reeval_seeds: 4
