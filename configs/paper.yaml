# The paper's setting (Ebrahimi, Roshanian, Bataleblu, JAST 2024) with the calibrated values
# of docs/model.md §9 for what the paper does not state. Every key is optional: a missing key
# takes the default in csc_env/config/schema.py, which equals the value here.
region:
  width_m: 10000.0        # 10 x 10 km^2 surveillance area (paper, sec. 4)
  height_m: 10000.0
  cell_dx_m: 50.0         # 50 x 50 m^2 cells -> 200 x 200 grid (paper, sec. 4)
  cell_dy_m: 50.0
prior:
  n_bumps: 5              # calibrated (docs/model.md §9): Gaussian mixture of 5 equal-weight bumps
  sigma_min_m: 2000.0     # calibrated: bump sigma ~ U(2000, 3000) m
  sigma_max_m: 3000.0
  p_floor: 0.3            # calibrated: P0 = p_floor + (p_peak - p_floor) g / max g
  p_peak: 0.8
  n_targets: 80           # paper: 80 targets drawn from the prior
  prior_path: null        # or a .npy (ny, nx) map in (0, 1)
  targets_path: null      # or a .npy bool mask / (n, 2) [iy, ix] cells
uav:
  altitude_m: 700.0       # calibrated (not in the paper): R_s = 700 tan(0.4) = 296 m
  fov_half_angle_rad: 0.4 # paper: half-angle of FOV 0.4 rad
  turn_rate_max_rad_s: 0.3  # paper: maximum turn rate 0.3 rad/s (eq. 10)
  boundary: reflect       # docs/model.md §3: mirror the heading at the region's edge ("none": fly on)
sensor:
  p_detect: 0.9           # paper: p = 0.9
  p_false_alarm: 0.1      # paper: q = 0.1
fusion:
  mode: consensus         # paper: consensus fusion (eq. 5); "sum" or "none" to compare
  comm_range_m: null      # paper: unlimited communication range
uncertainty:
  k_phi: 0.75             # calibrated (not in the paper): phi = exp(-k_phi |Q|)
  p_detect_belief: 0.9    # belief detection: fused P >= 0.9 at t_f
mission:
  duration_s: 120.0       # paper: t_f = 120 s
  dt_s: 1.0               # calibrated (not in the paper)
  segregated: true        # four sub-missions (the paper's strategy)
  design:                 # Table 4 point
    n_cx: 160
    n_cy: 112
    team_sizes: [16, 14, 15, 9]
    psi0_deg: 60.2014
    speed_m_s: 72.6563
  g1_limit: 0.5           # Table 3: mean phibar ratio <= 0.5
  g2_detected_fraction: 0.6   # Table 3: detected / N_T >= 0.6
bounds:                   # Table 2
  n_cx: [40, 160]
  n_cy: [40, 160]
  team_size: [3, 20]
  psi0_deg: [0.0, 90.0]
  speed_m_s: [40.0, 75.0]
controller:
  solver: exact           # closed-form minimiser of J_i (docs/model.md §7); "gradient" for eq. 10 iterations
  gradient_iterations: 50
  gradient_step: 0.5
  greedy_horizon: 6       # greedy (docs/greedy.md): look-ahead steps, tuned on worlds 1000..1029
  greedy_turns: 5         # greedy: candidate turn rates, odd
  greedy_paths: constant  # greedy: "constant" turn rates or "turn-straight"
  greedy_fallback: centroid  # greedy: a UAV whose paths all miss its sub-area turns to its centroid
  planner_turns: 5        # planner (docs/greedy.md): turn-rate levels of a move, odd
  planner_blocks: [8]     # planner: block lengths (steps) of the local search's moves (small.yaml: [8, 4, 2])
  planner_sweeps: 1       # planner: local-search passes per search
  planner_first_sweeps: 4 # planner: passes at the first step
  planner_init_look: 6    # planner: look-ahead of the greedy that gives the first plan
  planner_horizon: 56     # planner: steps planned ahead, 0 = to t_f (tuned on worlds 1000..1005 for <= 10 s a mission; small.yaml: 0)
  planner_sweep_every: 2  # planner: a local search every 2 steps, the plan flown between (small.yaml: 1)
  planner_belief: map     # planner: what weighs a look's outcomes, map (the map's own P) | targets (the world's draw of prior.n_targets; docs/greedy.md)
  planner_reseed: 4       # planner-seeded:SPEC (the planner seeded by the policy SPEC): SPEC flown forward again every 4 steps
env:
  obs_window: 21
  obs_coarse: 8
  obs_mode: flat
  obs_last_turn: false    # append the UAV's own last turn rate (docs/env.md)
  obs_teammates: 0        # append the n nearest teammates' offset, heading and turn (6 floats each)
  action_mode: continuous
  n_discrete_actions: 5
  reward:
    w_uncertainty: 1.0
    w_detection: 0.0
    w_outside: 0.0
    team_credit: 1.0
optimizer:                # paper: NSGA-II, population 50, 30 generations, pc 0.8, pm 0.2
  population: 50
  generations: 30
  crossover_prob: 0.8
  mutation_prob: 0.2
  seeds_per_individual: 1
  reeval_seeds: 10
  seed: 1
  policy: gradient
world_seed: 0
sensor_seed: 0
