"""The team planner: hand-worked numbers and its plain twin (tests/reference_planner.py).

configs/small.yaml: 50 m cells, R_s = 300 tan(0.4) = 127 m, v = 25 m/s, dt = 1 s,
psi_dot_max = 0.3 rad/s, p = 0.9, q = 0.1, k_phi = 0.75, teams of 2 (consensus: a look moves
the team's map by 1/2 of a full update).
"""

import math

import numpy as np
import pytest

from csc_baselines import make_policy
from csc_baselines import _planner_kernels as kern
from csc_baselines.greedy import candidate_plans, candidate_turn_rates, look_scale
from csc_baselines.planner import PlannerPolicy
from csc_env.config import load_config
from csc_env.core import Simulation
from csc_env.experiment.missions import run_missions

from reference_planner import (ReferencePlannerPolicy, improve_reference, rollout_reference,
                               score_of, team_counts)


def small(**overrides):
    return load_config("configs/small.yaml", overrides=overrides)


def team_args(sim, b, t):
    idx = sim.team_members[t][sim.team_members[t] >= 0]
    g = sim.grid
    world = (g.dx, g.dy, sim.footprint_radius ** 2, sim.speed, sim.dt, g.width, g.height,
             sim.cfg.uav.boundary == "reflect")
    sensor = (sim.p, sim.q, sim.inc_hit, sim.inc_miss, float(look_scale(sim)[t]), sim.k_phi)
    return (idx, np.ascontiguousarray(sim.pos[b, idx]), np.ascontiguousarray(sim.heading[b, idx]),
            np.ascontiguousarray(sim.log_odds[b, sim.map_of_agent[idx[0]]]),
            sim.layout.rects[t].astype(np.int64), world, sensor)


def map_belief(qmap):
    """The kernels' belief arguments of ``planner_belief: map``: the map's own ``P``."""
    return np.zeros_like(qmap), 1.0


def randomise(sim, rng):
    sim.log_odds[:] = rng.normal(0.0, 1.5, sim.log_odds.shape)
    sim.log_odds[rng.random(sim.log_odds.shape) < 0.2] = 0.0
    sim.pos[:] = rng.uniform(0, 1, sim.pos.shape) * [sim.grid.width, sim.grid.height]
    sim.heading[:] = rng.uniform(-math.pi, math.pi, sim.heading.shape)


def test_plan_value_by_hand():
    # one cell at P = 1/2 (Q = 0) looked at once, scale 1/2: a positive look (probability
    # 0.5 * 0.9 + 0.5 * 0.1 = 1/2) gives Q = ln(1/9) / 2, a negative one ln 9 / 2, so
    # E[phi] = exp(-0.75 ln 9 / 2) = 9 ** -0.375 and the look removes 1 - 9 ** -0.375 = 0.5613
    q = np.zeros((1, 1))
    counts = np.ones((1, 1), dtype=np.int64)
    touched = np.zeros((1, 2), dtype=np.int64)
    pw_p, pw_q = kern._powers(0.1, 4), kern._powers(0.9, 4)
    hit, miss = math.log(0.1 / 0.9), math.log(0.9 / 0.1)
    v = kern.plan_value(q, counts, touched, 1, 0.5 * miss, 0.5 * (hit - miss), 0.75, pw_p, pw_q,
                        0.9, 0.1, *map_belief(q))
    assert v == pytest.approx(1 - 9 ** -0.375, rel=1e-12)
    assert 1 - 9 ** -0.375 == pytest.approx(0.5613, abs=1e-4)
    # twice: k positives of 2 with probability 1/2 (0.81 + 0.01), 1/2 (0.18 + 0.18),
    # 1/2 (0.01 + 0.81); Q = -ln 9, 0, ln 9: E = 0.41 * 2 * 9 ** -0.75 + 0.18
    counts[0, 0] = 2
    v2 = kern.plan_value(q, counts, touched, 1, 0.5 * miss, 0.5 * (hit - miss), 0.75, pw_p,
                         pw_q, 0.9, 0.1, *map_belief(q))
    assert v2 == pytest.approx(1 - (0.82 * 9 ** -0.75 + 0.18), rel=1e-12)


@pytest.mark.parametrize("overrides, segregated, spare", [
    ({"mission.duration_s": 14.0}, True, 0),
    ({"mission.duration_s": 10.0, "mission.design.team_sizes": [3, 1, 2, 2]}, True, 0),
    ({"mission.duration_s": 10.0, "uav.boundary": "none"}, True, 0),
    ({"mission.duration_s": 10.0, "fusion.mode": "sum"}, False, 0),
    ({"mission.duration_s": 12.0, "mission.design.team_sizes": [1, 3, 2, 1]}, False, 0),
    # a plan longer than the horizon: the steps beyond it are neither scored nor changed
    ({"mission.duration_s": 12.0, "uav.boundary": "none", "fusion.mode": "sum"}, True, 5),
])
def test_local_search_equals_twin(overrides, segregated, spare):
    cfg = small(**overrides)
    rng = np.random.default_rng(len(str(overrides)))
    sim = Simulation(cfg, batch=1, segregated=segregated)
    sim.reset(world_seeds=[5])
    randomise(sim, rng)
    levels = np.sort(candidate_turn_rates(5, cfg.uav.turn_rate_max_rad_s))
    blocks = np.array([4, 2], dtype=np.int64)
    for t in range(len(sim.layout.rects)):
        idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, t)
        H = sim.n_steps - spare
        start = rng.choice(levels, size=(len(idx), H + spare))
        plans = start.copy()
        score = kern.improve_team_plans(pos, heading, plans, H, qmap, rect, *world, levels,
                                        blocks, 2, *sensor, *kern.value_table(rect),
                                        *map_belief(qmap))
        np.testing.assert_array_equal(plans[:, H:], start[:, H:])
        plans, start = plans[:, :H], start[:, :H]
        ref = start.copy()
        states = [(*pos[m], heading[m]) for m in range(len(idx))]
        ref_score = improve_reference(sim, t, states, ref, qmap, levels, (4, 2), 2)
        np.testing.assert_array_equal(plans, ref)
        assert score == pytest.approx(ref_score, rel=1e-9, abs=1e-12)
        # the reported score is the final plans' value, recomputed from scratch, and the
        # search never lowers it
        scale = float(look_scale(sim)[t])
        assert score == pytest.approx(
            score_of(sim, qmap, team_counts(sim, t, states, plans), scale), rel=1e-9, abs=1e-12)
        assert score >= score_of(sim, qmap, team_counts(sim, t, states, start), scale) - 1e-12


@pytest.mark.parametrize("look", [1, 3, 6])
def test_rollout_equals_twin(look):
    cfg = small(**{"mission.duration_s": 12.0})
    rng = np.random.default_rng(look)
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[7])
    randomise(sim, rng)
    cands = candidate_plans(5, look, cfg.uav.turn_rate_max_rad_s)
    for t in range(len(sim.layout.rects)):
        idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, t)
        plans = np.zeros((len(idx), sim.n_steps))
        kern.greedy_rollout(pos, heading, plans, sim.n_steps, qmap, rect, *world,
                            np.ascontiguousarray(cands), look, *sensor,
                            *kern.value_table(rect), *map_belief(qmap))
        states = [(*pos[m], heading[m]) for m in range(len(idx))]
        ref = rollout_reference(sim, t, states, sim.n_steps, qmap, cands, look)
        np.testing.assert_array_equal(plans, ref)


def test_rollout_when_every_candidate_raises_the_uncertainty_equals_twin():
    """A map at P = 0.85 to 0.97, and a belief that no cell holds a target: every look comes
    back negative and moves the map towards P = 1/2, so every 3-step candidate's gain is
    negative (a team of 2: three looks move a cell's log-odds by 3.3 of its -1.7 to -3.5). The forward greedy takes the best of them
    (before, with every gain below -1, it kept the first candidate and left the chosen path
    unset: garbage positions, and a rollout that could run for hours). The map is drawn until
    the first candidate is not the best, so keeping it is wrong."""
    from reference_greedy import look_counts, path_of

    cfg = small(**{"mission.duration_s": 12.0})
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[1])
    cands = candidate_plans(5, 3, cfg.uav.turn_rate_max_rad_s)  # 3 steps: at most 3 looks a cell
    none = (np.full((sim.grid.ny, sim.grid.nx), 50.0), 0.0)  # 1 / (1 + e^50): no target
    prob = np.full((sim.grid.ny, sim.grid.nx), 1.0 / (1.0 + math.exp(50.0)))
    g = sim.grid
    for seed in range(200):
        p0 = np.random.default_rng(seed).uniform(0.85, 0.97, sim.log_odds.shape)
        sim.log_odds[:] = np.log((1.0 - p0) / p0)
        idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, 0)
        pos[:] = [0.5 * (rect[0] + rect[1]) * g.dx, 0.5 * (rect[2] + rect[3]) * g.dy]
        states = [(*pos[m], heading[m]) for m in range(len(idx))]
        x, y, psi = states[0]
        gains = [score_of(sim, qmap, look_counts(sim, path_of(sim, x, y, psi, c[:3]), 0),
                          sensor[4], prob=prob) for c in cands]
        if max(gains) < -1.0 and int(np.argmax(gains)) != 0:
            break
    else:
        raise AssertionError("no map where the first candidate is not the best")
    plans = np.zeros((len(idx), sim.n_steps))
    kern.greedy_rollout(pos, heading, plans, sim.n_steps, qmap, rect, *world,
                        np.ascontiguousarray(cands), 3, *sensor, *kern.value_table(rect), *none)
    ref = rollout_reference(sim, 0, states, sim.n_steps, qmap, cands, 3, prob)
    np.testing.assert_array_equal(plans, ref)
    assert plans[0, 0] == cands[int(np.argmax(gains)), 0]  # the best of the negative gains


def test_rollout_spreads_a_team():
    # two UAVs side by side, 150 m apart heading north over a uniform P = 1/2 map: flown
    # forward, the second one does not copy the first one's path (its looks would be the
    # first one's, worth less): their paths differ
    cfg = small(**{"mission.duration_s": 12.0})
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[0])
    sim.log_odds[:] = 0.0
    idx, _, _, qmap, rect, world, sensor = team_args(sim, 0, 0)
    pos = np.array([[500.0, 300.0], [500.0, 300.0]])
    heading = np.array([math.pi / 2, math.pi / 2])
    plans = np.zeros((2, sim.n_steps))
    cands = np.ascontiguousarray(candidate_plans(5, 6, cfg.uav.turn_rate_max_rad_s))
    kern.greedy_rollout(pos, heading, plans, sim.n_steps, qmap, rect, *world, cands, 6, *sensor,
                        *kern.value_table(rect), *map_belief(qmap))
    assert not np.array_equal(plans[0], plans[1])


@pytest.mark.parametrize("overrides, segregated, kw", [
    ({"mission.duration_s": 8.0}, True, {}),
    ({"mission.duration_s": 6.0, "fusion.mode": "none"}, True, {}),
    ({"mission.duration_s": 6.0}, False, {}),
    # a bounded horizon and a search every other step: the kernel keeps its table of
    # expectations from step to step, the twin recomputes everything
    ({"mission.duration_s": 12.0}, True, {"horizon": 5, "sweep_every": 2}),
    ({"mission.duration_s": 9.0, "uav.boundary": "none", "fusion.mode": "sum",
      "mission.design.team_sizes": [3, 1, 2, 2]}, True, {"horizon": 4}),
    ({"mission.duration_s": 9.0}, False, {"horizon": 6, "sweep_every": 3}),
])
def test_missions_equal_twin(overrides, segregated, kw):
    cfg = small(**overrides)
    kw = dict(blocks=(4, 2), first_sweeps=2, **kw)
    fast = run_missions(cfg, PlannerPolicy(**kw), world_seeds=[3], segregated=segregated)
    slow = run_missions(cfg, ReferencePlannerPolicy(**kw), world_seeds=[3],
                        segregated=segregated)
    np.testing.assert_array_equal(fast.paths, slow.paths)
    assert fast.metrics[0].f2 == slow.metrics[0].f2


@pytest.mark.parametrize("kw", [{}, {"horizon": 7, "sweep_every": 2}])
def test_missions_are_batch_invariant(kw):
    cfg = small(**{"mission.duration_s": 20.0})
    batch = run_missions(cfg, PlannerPolicy(**kw), world_seeds=[0, 1, 2])
    alone = run_missions(cfg, PlannerPolicy(**kw), world_seeds=[2])
    np.testing.assert_array_equal(batch.paths[2], alone.paths[0])
    assert batch.metrics[2].f2 == alone.metrics[0].f2


@pytest.mark.parametrize("overrides, block", [
    ({"mission.duration_s": 12.0}, 4),
    ({"mission.duration_s": 10.0, "uav.boundary": "none", "fusion.mode": "sum"}, 3),
    ({"mission.duration_s": 10.0, "mission.design.team_sizes": [3, 1, 2, 2]}, 1),
])
def test_move_values_equal_the_scores_recomputed_from_scratch(overrides, block):
    # team_move_values' gain of setting member m's first `block` steps to level u equals the
    # score of those plans minus the score of the plans, both recomputed from scratch (the
    # twin's score_of), and it changes neither the plans nor anything the search reads
    cfg = small(**overrides)
    rng = np.random.default_rng(block)
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[3])
    randomise(sim, rng)
    levels = np.sort(candidate_turn_rates(5, cfg.uav.turn_rate_max_rad_s))
    H = sim.n_steps
    spread = []
    for t in range(len(sim.layout.rects)):
        idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, t)
        plans = rng.choice(levels, size=(len(idx), H))
        plans[0, :block] = levels[1]  # one member whose block is already a level
        before = plans.copy()
        gains = kern.team_move_values(pos, heading, plans, H, qmap, rect, *world, levels, block,
                                      *sensor, *kern.value_table(rect), *map_belief(qmap))
        np.testing.assert_array_equal(plans, before)
        assert gains.shape == (len(idx), len(levels))
        assert gains[0, 1] == 0.0
        states = [(*pos[m], heading[m]) for m in range(len(idx))]
        scale = float(look_scale(sim)[t])
        base = score_of(sim, qmap, team_counts(sim, t, states, plans), scale)
        for m in range(len(idx)):
            for li, u in enumerate(levels):
                moved = plans.copy()
                moved[m, :block] = u
                want = score_of(sim, qmap, team_counts(sim, t, states, moved), scale) - base
                assert gains[m, li] == pytest.approx(want, rel=1e-9, abs=1e-12), (t, m, li)
        spread.append(np.ptp(gains))
        # the search from those plans is the one without the values computed first
        a, b = plans.copy(), plans.copy()
        kern.team_move_values(pos, heading, a, H, qmap, rect, *world, levels, block, *sensor,
                              *kern.value_table(rect), *map_belief(qmap))
        blocks = np.array([4, 2], dtype=np.int64)
        sa = kern.improve_team_plans(pos, heading, a, H, qmap, rect, *world, levels, blocks, 1,
                                     *sensor, *kern.value_table(rect), *map_belief(qmap))
        sb = kern.improve_team_plans(pos, heading, b, H, qmap, rect, *world, levels, blocks, 1,
                                     *sensor, *kern.value_table(rect), *map_belief(qmap))
        np.testing.assert_array_equal(a, b)
        assert sa == sb
    assert max(spread) > 0.01  # on some team the moves are worth different amounts


def test_a_kept_table_is_refreshed_where_the_map_changed():
    # the table of expectations filled on one map, then passed with another map that differs
    # in some cells, gives the search a fresh table gives (and the twin)
    cfg = small(**{"mission.duration_s": 10.0})
    rng = np.random.default_rng(11)
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[2])
    randomise(sim, rng)
    levels = np.sort(candidate_turn_rates(5, cfg.uav.turn_rate_max_rad_s))
    blocks = np.array([4, 2], dtype=np.int64)
    idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, 0)
    H = sim.n_steps
    start = rng.choice(levels, size=(len(idx), H))
    kept = kern.value_table(rect)
    kern.improve_team_plans(pos, heading, start.copy(), H, qmap, rect, *world, levels, blocks, 2,
                            *sensor, *kept, *map_belief(qmap))
    assert (kept[0] >= 0).any()
    qmap2 = qmap.copy()
    qmap2[rng.random(qmap.shape) < 0.5] += 0.7
    a, b = start.copy(), start.copy()
    sa = kern.improve_team_plans(pos, heading, a, H, qmap2, rect, *world, levels, blocks, 2,
                                 *sensor, *kept, *map_belief(qmap))
    sb = kern.improve_team_plans(pos, heading, b, H, qmap2, rect, *world, levels, blocks, 2,
                                 *sensor, *kern.value_table(rect),
                                        *map_belief(qmap))
    np.testing.assert_array_equal(a, b)
    assert sa == sb
    ref = start.copy()
    states = [(*pos[m], heading[m]) for m in range(len(idx))]
    ref_score = improve_reference(sim, 0, states, ref, qmap2, levels, (4, 2), 2)
    np.testing.assert_array_equal(a, ref)
    assert sa == pytest.approx(ref_score, rel=1e-9, abs=1e-12)


def test_a_rollout_with_a_kept_table_equals_one_with_a_fresh_table():
    """The forward greedy reads and fills the team's table: a table kept from another map is
    refreshed where the map differs, and gives the rollout a fresh table gives."""
    cfg = small(**{"mission.duration_s": 12.0})
    rng = np.random.default_rng(21)
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[2])
    randomise(sim, rng)
    idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, 1)
    g = sim.grid  # the team starts at its sub-area's centre
    pos[:] = [0.5 * (rect[0] + rect[1]) * g.dx, 0.5 * (rect[2] + rect[3]) * g.dy]
    cands = np.ascontiguousarray(candidate_plans(5, 6, cfg.uav.turn_rate_max_rad_s))
    kept = kern.value_table(rect)
    first = np.zeros((len(idx), sim.n_steps))
    kern.greedy_rollout(pos, heading, first, sim.n_steps, qmap, rect, *world, cands, 6, *sensor,
                        *kept, *map_belief(qmap))
    assert (kept[0] >= 0).any()  # it kept what it computed
    qmap2 = qmap.copy()
    qmap2[rect[2]:rect[3], rect[0]:rect[0] + 5] += 0.7  # part of the map changes
    a, b = np.zeros_like(first), np.zeros_like(first)
    kern.greedy_rollout(pos, heading, a, sim.n_steps, qmap2, rect, *world, cands, 6, *sensor,
                        *kept, *map_belief(qmap2))
    kern.greedy_rollout(pos, heading, b, sim.n_steps, qmap2, rect, *world, cands, 6, *sensor,
                        *kern.value_table(rect), *map_belief(qmap2))
    np.testing.assert_array_equal(a, b)


def test_plans_start_from_the_rollout_and_improve_it():
    # at the first step the team's score is at least the forward-flown greedy's (the search
    # starts there and never goes down)
    cfg = small()
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[4])
    pol = PlannerPolicy()
    pol.reset(sim)
    pol.act(sim)
    cands = np.ascontiguousarray(candidate_plans(5, 6, cfg.uav.turn_rate_max_rad_s))
    levels = np.sort(candidate_turn_rates(5, cfg.uav.turn_rate_max_rad_s))
    for t in range(len(sim.layout.rects)):
        idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, t)
        plans = np.zeros((len(idx), sim.n_steps))
        kern.greedy_rollout(pos, heading, plans, sim.n_steps, qmap, rect, *world, cands, 6,
                            *sensor, *kern.value_table(rect), *map_belief(qmap))
        # 0 sweeps: the rollout's own score
        rollout = kern.improve_team_plans(pos, heading, plans.copy(), sim.n_steps, qmap, rect,
                                          *world, levels, np.array([1], dtype=np.int64), 0,
                                          *sensor, *kern.value_table(rect),
                                        *map_belief(qmap))
        assert pol.last_scores[0, t] >= rollout > 0


@pytest.mark.parametrize("kwargs, field", [({"n_turns": 4}, "n_turns"), ({"n_turns": 1}, "n_turns"),
                                           ({"blocks": ()}, "blocks"), ({"blocks": (0,)}, "blocks"),
                                           ({"sweeps": 0}, "sweeps"),
                                           ({"first_sweeps": 1.5}, "first_sweeps"),
                                           ({"init_look": -1}, "init_look"),
                                           ({"horizon": -1}, "horizon"),
                                           ({"horizon": 2.5}, "horizon"),
                                           ({"sweep_every": 0}, "sweep_every"),
                                           ({"reseed": -1}, "reseed"),
                                           ({"belief": "truth"}, "belief"),
                                           ({"seed_policy": "gradient"}, "seed_policy")])
def test_bad_arguments(kwargs, field):
    with pytest.raises(ValueError, match=f"planner: {field}"):
        PlannerPolicy(**kwargs)


def test_registered():
    cfg = small()
    pol = make_policy("planner", cfg)
    assert isinstance(pol, PlannerPolicy) and not pol.uses_observations


def test_settings_from_the_config():
    cfg = small(**{"controller.planner_blocks": [6, 3], "controller.planner_turns": 7,
                   "controller.planner_sweeps": 2, "controller.planner_first_sweeps": 3,
                   "controller.planner_init_look": 0, "controller.planner_horizon": 9,
                   "controller.planner_sweep_every": 3, "controller.planner_reseed": 5,
                   "controller.planner_belief": "targets"})
    pol = make_policy("planner", cfg)
    assert (pol.n_turns, list(pol.blocks), pol.sweeps, pol.first_sweeps, pol.init_look,
            pol.horizon, pol.sweep_every, pol.belief) == (7, [6, 3], 2, 3, 0, 9, 3, "targets")
    assert make_policy("planner", small()).belief == "map"  # the default
    assert pol.seed_policy is None and pol.reseed == 0  # the plain planner never reseeds
    seeded = make_policy("planner-seeded:gradient", cfg)
    assert seeded.reseed == 5 and seeded.seed_policy.name == "gradient"
    assert seeded.name == "planner-seeded:gradient" and seeded.horizon == 9
    from csc_env.config import ConfigError

    with pytest.raises(ConfigError, match="planner_reseed"):
        small(**{"controller.planner_reseed": -1})
    with pytest.raises(ConfigError, match="planner_belief"):
        small(**{"controller.planner_belief": "truth"})
    with pytest.raises(ConfigError, match="needs an argument: planner-seeded:SPEC"):
        make_policy("planner-seeded", cfg)
    with pytest.raises(ConfigError, match="unknown policy 'zigzag'"):
        make_policy("planner-seeded:zigzag", cfg)

    with pytest.raises(ConfigError, match="planner_horizon"):
        small(**{"controller.planner_horizon": -1})
    with pytest.raises(ConfigError, match="planner_sweep_every"):
        small(**{"controller.planner_sweep_every": 0})

    with pytest.raises(ConfigError, match="planner_turns must be odd"):
        small(**{"controller.planner_turns": 6})
    with pytest.raises(ConfigError, match="planner_blocks must be >= 1"):
        small(**{"controller.planner_blocks": [4, 0]})


# --- planner_belief: targets ---------------------------------------------------------------

def test_plan_value_with_the_targets_belief_by_hand():
    # a cell whose prior is P0 = 1/2 (Q0 = 0) and whose world gives it rho = 0.1, after one
    # negative look of a team of 2 (scale 1/2): the map reads Q = ln(9)/2 (P = 1/4), the world's
    # posterior odds of "no target" are 9 * 9 = 81 (rho' = 1/82). One more look: positive ->
    # Q = 0 (phi 1), negative -> Q = ln 9 (phi 9 ** -0.75). The map weighs the positive one by
    # 1/4 * 0.9 + 3/4 * 0.1 = 0.3, the world's posterior by 0.9/82 + 0.1 * 81/82 = 9/82.
    q = np.full((1, 1), 0.5 * math.log(9))
    counts = np.ones((1, 1), dtype=np.int64)
    touched = np.zeros((1, 2), dtype=np.int64)
    pw_p, pw_q = kern._powers(0.1, 4), kern._powers(0.9, 4)
    hit, miss = math.log(0.1 / 0.9), math.log(0.9 / 0.1)
    args = (q, counts, touched, 1, 0.5 * miss, 0.5 * (hit - miss), 0.75, pw_p, pw_q, 0.9, 0.1)
    now = 9 ** -0.375
    assert kern.plan_value(*args, *map_belief(q)) == pytest.approx(
        now - (0.3 + 0.7 * 9 ** -0.75), rel=1e-12)
    # belief_calibration's a = ln((1 - rho)/rho) - Q0/scale = ln 9, b = 1/scale = 2
    cal = (np.full((1, 1), math.log(9)), 2.0)
    assert kern.plan_value(*args, *cal) == pytest.approx(
        now - (9 / 82 + 73 / 82 * 9 ** -0.75), rel=1e-12)
    assert kern.outcome_probability(q[0, 0], *map(float, (cal[0][0, 0], cal[1]))) == pytest.approx(1 / 82)


def test_target_density_is_the_worlds_draw():
    """Proportional to the mixture (P0 - p_floor), summing to prior.n_targets; the posterior
    through belief_calibration equals the twin's Bayes on odds."""
    from csc_baselines.planner import belief_calibration, target_density
    from csc_env.core.world import make_world
    from csc_env.policy import SimView

    from reference_planner import target_posterior

    cfg = small()
    sim = Simulation(cfg, batch=2)
    sim.reset(world_seeds=[4, 9])
    view = SimView(sim)
    for b in range(2):
        rho = target_density(view, b)
        g = make_world(cfg, [4, 9][b]).prior - cfg.prior.p_floor  # the mixture, up to a factor
        assert rho.sum() == pytest.approx(cfg.prior.n_targets, rel=1e-12)
        np.testing.assert_allclose(rho / rho.max(), g / g.max(), rtol=1e-9)
        assert rho.max() < 0.05  # 16 targets on 1600 cells: far below the map's 0.3 to 0.8
    randomise(sim, np.random.default_rng(3))
    for t, scale in enumerate(look_scale(sim)):
        qmap = sim.log_odds[1, sim.map_of_agent[sim.team_members[t][0]]]
        a, bb = belief_calibration(view, 1, float(scale), "targets")
        got = 1.0 / (1.0 + np.exp(a + bb * qmap))
        np.testing.assert_allclose(got, target_posterior(sim, 1, qmap, float(scale)), rtol=1e-9)
        a0, b0 = belief_calibration(view, 1, float(scale), "map")
        assert not a0.any() and b0 == 1.0


@pytest.mark.parametrize("overrides, segregated", [
    ({"mission.duration_s": 12.0}, True),
    ({"mission.duration_s": 10.0, "mission.design.team_sizes": [3, 1, 2, 2]}, False),
])
def test_targets_belief_search_and_rollout_equal_twin(overrides, segregated):
    from csc_baselines.planner import belief_calibration
    from csc_env.policy import SimView

    from reference_planner import target_posterior

    cfg = small(**overrides)
    rng = np.random.default_rng(11)
    sim = Simulation(cfg, batch=1, segregated=segregated)
    sim.reset(world_seeds=[6])
    randomise(sim, rng)
    levels = np.sort(candidate_turn_rates(5, cfg.uav.turn_rate_max_rad_s))
    cands = candidate_plans(5, 4, cfg.uav.turn_rate_max_rad_s)
    blocks = np.array([4, 2], dtype=np.int64)
    for t in range(len(sim.layout.rects)):
        idx, pos, heading, qmap, rect, world, sensor = team_args(sim, 0, t)
        cal = belief_calibration(SimView(sim), 0, sensor[4], "targets")
        prob = target_posterior(sim, 0, qmap, sensor[4])
        states = [(*pos[m], heading[m]) for m in range(len(idx))]
        plans = np.zeros((len(idx), sim.n_steps))
        kern.greedy_rollout(pos, heading, plans, sim.n_steps, qmap, rect, *world,
                            np.ascontiguousarray(cands), 4, *sensor, *kern.value_table(rect), *cal)
        np.testing.assert_array_equal(
            plans, rollout_reference(sim, t, states, sim.n_steps, qmap, cands, 4, prob))
        start = rng.choice(levels, size=(len(idx), sim.n_steps))
        plans, ref = start.copy(), start.copy()
        score = kern.improve_team_plans(pos, heading, plans, sim.n_steps, qmap, rect, *world,
                                        levels, blocks, 2, *sensor, *kern.value_table(rect), *cal)
        ref_score = improve_reference(sim, t, states, ref, qmap, levels, (4, 2), 2, prob)
        np.testing.assert_array_equal(plans, ref)
        assert score == pytest.approx(ref_score, rel=1e-9, abs=1e-12)
        # the two beliefs disagree: the map's score of the same plans differs
        assert score != pytest.approx(score_of(sim, qmap, team_counts(sim, t, states, plans),
                                               sensor[4]), rel=1e-6)


def test_targets_belief_missions_equal_twin():
    cfg = small(**{"mission.duration_s": 10.0})
    kw = dict(blocks=(4, 2), first_sweeps=2, horizon=6, sweep_every=2, belief="targets")
    fast = run_missions(cfg, PlannerPolicy(**kw), world_seeds=[3, 8])
    slow = run_missions(cfg, ReferencePlannerPolicy(**kw), world_seeds=[3, 8])
    np.testing.assert_array_equal(fast.paths, slow.paths)
    assert [m.f2 for m in fast.metrics] == [m.f2 for m in slow.metrics]
    plain = run_missions(cfg, PlannerPolicy(**{**kw, "belief": "map"}), world_seeds=[3, 8])
    assert not np.array_equal(fast.paths, plain.paths)  # the belief changes the flights


# --- seeded by a policy (planner-seeded:SPEC) --------------------------------------------------

def _team_states(sim, t):
    idx = sim.team_members[t][sim.team_members[t] >= 0]
    return idx, [(*sim.pos[0, m], sim.heading[0, m]) for m in idx]


def test_the_imagined_copy_holds_only_what_a_policy_knows():
    """The copy builds the mission's observations at its step, has no targets and senses with
    keys of its own; a policy's rollout from it does not depend on the true targets (which do
    change the real flight) and starts with the policy's own action."""
    pytest.importorskip("stable_baselines3")
    from csc_baselines.planner import imagined_copy, policy_rollout
    from csc_env.core import World, make_world
    from csc_env.envs.observation import observation_builder_for
    from csc_env.policy import SimView

    cfg = small(**{"mission.duration_s": 10.0})
    learned = make_policy("learned", cfg)
    settings = learned.observation_settings(cfg)
    worlds = [make_world(cfg, w) for w in (3, 4)]
    rng = np.random.default_rng(0)
    moved = [World(grid=w.grid, prior=w.prior, targets=np.stack(
        [rng.choice(w.grid.ny, 12, replace=False), rng.choice(w.grid.nx, 12, replace=False)], 1))
        for w in worlds]

    def mission(ws):
        sim = Simulation(cfg, batch=2, record=False)
        sim.reset(worlds=ws, sensor_seeds=[7, 8])
        return sim, observation_builder_for(sim, settings)

    (sim, builder), (sim2, builder2) = mission(worlds), mission(moved)
    for s, b in ((sim, builder), (sim2, builder2)):
        for _ in range(4):
            s.step(learned.act(SimView(s), b.build()))
    assert not np.array_equal(sim.log_odds, sim2.log_odds)  # the targets matter in flight
    img = imagined_copy(SimView(sim))
    assert img.k == sim.k == 4 and (img.target_id == -1).all()
    assert not np.isin(img.keys, sim.keys).any()
    np.testing.assert_array_equal(observation_builder_for(img, settings).build(), builder.build())
    # at the first step the two missions hold the same knowledge: the same rollout
    fresh, fresh2 = mission(worlds)[0], mission(moved)[0]
    plans = policy_rollout(learned, SimView(fresh))
    assert plans.shape == (2, cfg.n_agents, fresh.n_steps)
    np.testing.assert_array_equal(plans, policy_rollout(learned, SimView(fresh2)))
    np.testing.assert_array_equal(plans[:, :, 0], learned.act(
        SimView(fresh), observation_builder_for(fresh, settings).build()))


def test_a_seeded_first_plan_is_the_twins_search_from_the_rollout():
    from csc_baselines.planner import policy_rollout
    from csc_env.policy import SimView

    cfg = small(**{"mission.duration_s": 10.0})
    pol = make_policy("planner-seeded:gradient", cfg)
    sim = Simulation(cfg, batch=1, record=False)
    sim.reset(world_seeds=[5], sensor_seeds=[5])
    start = policy_rollout(make_policy("gradient", cfg), SimView(sim))[0]
    pol.act(SimView(sim))
    levels = np.sort(candidate_turn_rates(pol.n_turns, cfg.uav.turn_rate_max_rad_s))
    changed = 0
    for t in range(sim.n_teams):
        idx, states = _team_states(sim, t)
        ref = start[idx].copy()
        score = improve_reference(sim, t, states, ref, sim.log_odds[0, 0], levels,
                                  tuple(pol.blocks), pol.first_sweeps)
        np.testing.assert_array_equal(pol._plans[0, idx], ref)
        assert pol.last_scores[0, t] == pytest.approx(score, rel=1e-9)
        changed += not np.array_equal(ref, start[idx])
    assert changed  # the search moved some team's plan away from the rollout


def test_a_reseed_keeps_the_better_of_the_carried_and_the_new_plan():
    from csc_baselines.planner import policy_rollout
    from csc_env.policy import SimView

    cfg = small(**{"mission.duration_s": 12.0, "controller.planner_reseed": 3})
    pol = make_policy("planner-seeded:gradient", cfg)
    sim = Simulation(cfg, batch=1, record=False)
    sim.reset(world_seeds=[6], sensor_seeds=[6])
    for _ in range(3):
        sim.step(pol.act(SimView(sim)))
    assert (pol.reseeds_won, pol.reseeds_lost) == (0, 0)  # steps 1 and 2 fly the plan on
    carried = pol._plans[0].copy()
    new = policy_rollout(make_policy("gradient", cfg), SimView(sim))[0]
    pol.act(SimView(sim))  # step 3: a reseed
    levels = np.sort(candidate_turn_rates(pol.n_turns, cfg.uav.turn_rate_max_rad_s))
    won = 0
    for t in range(sim.n_teams):
        idx, states = _team_states(sim, t)
        kept, fresh = carried[idx, 3:].copy(), new[idx].copy()
        s_kept = improve_reference(sim, t, states, kept, sim.log_odds[0, 0], levels,
                                   tuple(pol.blocks), pol.sweeps)
        s_new = improve_reference(sim, t, states, fresh, sim.log_odds[0, 0], levels,
                                  tuple(pol.blocks), pol.first_sweeps)
        best = fresh if s_new > s_kept else kept
        won += s_new > s_kept
        np.testing.assert_array_equal(pol._plans[0, idx, 3:], best)
        np.testing.assert_array_equal(pol._plans[0, idx, :3], carried[idx, :3])
    assert (pol.reseeds_won, pol.reseeds_lost) == (won, sim.n_teams - won)


def test_a_seeded_planner_flies_another_design_and_is_batch_invariant():
    # the optimiser flies designs other than the config's: the imagined copy takes the mission's
    # own layout, and each copy's flight does not depend on the batch it flies in
    from csc_env.config import DesignConfig

    cfg = small(**{"mission.duration_s": 8.0})
    design = DesignConfig(n_cx=16, n_cy=24, team_sizes=(1, 3, 2, 2), psi0_deg=10.0,
                          speed_m_s=20.0)
    pol = make_policy("planner-seeded:gradient", cfg)
    both = run_missions(cfg, pol, design=design, world_seeds=[1, 2], record_paths=False)
    one = run_missions(cfg, pol, design=design, world_seeds=[2], record_paths=False)
    assert both.metrics[1].f2 == one.metrics[0].f2
    assert both.metrics[0].f2 != both.metrics[1].f2


def test_a_random_seed_policy_is_keyed_by_the_missions_seeds_and_the_policy_seed():
    # random keys its draws by (policy seed, world seed, sensor seed): the imagined copy carries
    # the mission's seeds, and the planner hands its policy seed to the rollouts
    from csc_baselines.planner import imagined_copy
    from csc_env.policy import SimView

    cfg = small(**{"mission.duration_s": 8.0})
    sim = Simulation(cfg, batch=2, record=False)
    sim.reset(world_seeds=[3, 4], sensor_seeds=[5, 6])
    img = imagined_copy(SimView(sim))
    assert (img.world_seeds, img.sensor_seeds) == ([3, 4], [5, 6])
    runs = [run_missions(cfg, make_policy("planner-seeded:random", cfg), world_seeds=[3, 4],
                         policy_seed=s, record_paths=False) for s in (0, 0, 1)]
    f2 = [[m.f2 for m in r.metrics] for r in runs]
    assert f2[0] == f2[1] and f2[0] != f2[2]
    assert f2[0][0] != f2[0][1]


def test_recorded_values_are_those_of_the_plans_flown_and_change_no_action():
    # record_values flies exactly as without; at every step (searched or not) last_values are
    # team_move_values of the plans just chosen, from the state the step starts in
    from csc_env.policy import SimView

    cfg = small(**{"mission.duration_s": 12.0, "controller.planner_sweep_every": 2,
                   "controller.planner_blocks": [4, 2]})
    plain, rec = make_policy("planner-seeded:gradient", cfg), make_policy("planner-seeded:gradient", cfg)
    rec.record_values = True
    sims = [Simulation(cfg, batch=2, record=False) for _ in range(2)]
    for s in sims:
        s.reset(world_seeds=[4, 9], sensor_seeds=[4, 9])
    levels = np.sort(candidate_turn_rates(rec.n_turns, cfg.uav.turn_rate_max_rad_s))
    zeros = 0
    while not sims[0].done:
        u0, u1 = plain.act(SimView(sims[0])), rec.act(SimView(sims[1]))
        np.testing.assert_array_equal(u0, u1)
        assert rec.last_values.shape == (2, sims[1].n_agents, len(levels))
        assert np.isfinite(rec.last_values).all()
        sim, k = sims[1], sims[1].k
        horizon = rec.plan_steps(sim)
        for b in range(2):
            for t in range(sim.n_teams):
                idx, pos, heading, qmap, rect, world, sensor = team_args(sim, b, t)
                qmap = np.ascontiguousarray(sim.log_odds[b, sim.map_of_agent[idx[0]]])
                want = kern.team_move_values(
                    pos, heading, np.ascontiguousarray(rec._plans[b, idx, k:k + horizon]), horizon,
                    qmap, rect, *world, levels, 2, *sensor, *kern.value_table(rect),
                    *rec._calibration[(b, int(idx[0]))])
                np.testing.assert_allclose(rec.last_values[b, idx], want, rtol=1e-9, atol=1e-12)
                # where the next two planned steps hold a level (the seed policy's rates are
                # not levels until the search moves them), that level's value is 0
                for i in idx:
                    li = np.flatnonzero(levels == u1[b, i])
                    if len(li) and horizon >= 2 and np.all(rec._plans[b, i, k:k + 2] == u1[b, i]):
                        assert rec.last_values[b, i, li[0]] == 0.0
                        zeros += 1
        for s, u in zip(sims, (u0, u1)):
            s.step(u)
    assert plain.last_values is None
    assert zeros > 20
