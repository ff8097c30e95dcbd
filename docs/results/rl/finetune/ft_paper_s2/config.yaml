train:
  env_config: paper.yaml
  env_overrides:
    env.action_mode: discrete
    env.n_discrete_actions: 5
    env.obs_window: 21
    env.reward.credit: difference
  adapter: batched
  n_copies: 4
  total_timesteps: 7464960
  seed: 2
  checkpoint_every_steps: 933120
  torch_threads: 1
  deterministic_torch: true
  ppo:
    learning_rate: 0.0001
    lr_schedule: linear
    n_steps: 120
    batch_size: 6480
    n_epochs: 5
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    target_kl: null
    normalize_advantage: true
    log_std_init: -0.5
    net_arch:
    - 128
    - 128
    activation: tanh
    shared_trunk: 1
    reward_scale: 100.0
  eval:
    worlds: 8
    first_world_seed: 10000
    every_steps: 622080
  finetune:
    checkpoint: bc_paper
    critic_warmup_updates: 16
    kl_coef: 0.5
    kl_anneal_fraction: 0.5
  curriculum: []
  source_dir: /work/main/configs
env:
  region:
    width_m: 10000.0
    height_m: 10000.0
    cell_dx_m: 50.0
    cell_dy_m: 50.0
  prior:
    n_bumps: 5
    sigma_min_m: 2000.0
    sigma_max_m: 3000.0
    p_floor: 0.3
    p_peak: 0.8
    n_targets: 80
    prior_path: null
    targets_path: null
  uav:
    altitude_m: 700.0
    fov_half_angle_rad: 0.4
    turn_rate_max_rad_s: 0.3
    boundary: reflect
  sensor:
    p_detect: 0.9
    p_false_alarm: 0.1
  fusion:
    mode: consensus
    comm_range_m: null
  uncertainty:
    k_phi: 0.75
    p_detect_belief: 0.9
  mission:
    duration_s: 120.0
    dt_s: 1.0
    segregated: true
    design:
      n_cx: 160
      n_cy: 112
      team_sizes:
      - 16
      - 14
      - 15
      - 9
      psi0_deg: 60.2014
      speed_m_s: 72.6563
    g1_limit: 0.5
    g2_detected_fraction: 0.6
  bounds:
    n_cx:
    - 40
    - 160
    n_cy:
    - 40
    - 160
    team_size:
    - 3
    - 20
    psi0_deg:
    - 0.0
    - 90.0
    speed_m_s:
    - 40.0
    - 75.0
  controller:
    solver: exact
    gradient_iterations: 50
    gradient_step: 0.5
    greedy_horizon: 6
    greedy_turns: 5
    greedy_paths: constant
    greedy_fallback: centroid
    planner_turns: 5
    planner_blocks:
    - 8
    planner_sweeps: 1
    planner_first_sweeps: 4
    planner_init_look: 6
    planner_horizon: 56
    planner_sweep_every: 2
  env:
    obs_window: 21
    obs_coarse: 8
    obs_mode: flat
    obs_last_turn: false
    obs_teammates: 0
    action_mode: discrete
    n_discrete_actions: 5
    reward:
      w_uncertainty: 1.0
      w_detection: 0.0
      w_outside: 0.0
      team_credit: 1.0
      credit: difference
  optimizer:
    population: 50
    generations: 30
    crossover_prob: 0.8
    mutation_prob: 0.2
    seeds_per_individual: 1
    reeval_seeds: 10
    reeval_offset: null
    seed: 1
    policy: gradient
    replication: fixed
    initial_worlds: 3
    worlds_step: 2
    race_budget: 0
    world_correction: true
    constraint_correction: false
    race_z: 2.0
    race_sd_floor: 0.01
    objective: mean
    objective_quantile: 0.2
    objective_k: 1.0
    constraint: mean
    constraint_share: 0.8
  world_seed: 0
  sensor_seed: 0
