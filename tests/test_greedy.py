"""The greedy expected-information-gain planner: hand-worked numbers and its plain twin.

Hand-built cases use configs/small.yaml: a 2 x 2 km region of 50 m cells split at
(n_cX, n_cY) = (24, 20), S1 = [0, 1200] x [0, 1000] m; R_s = 300 tan(0.4) = 127 m; v = 25 m/s,
dt = 1 s, psi_dot_max = 0.3 rad/s; p = 0.9, q = 0.1, k_phi = 0.75.
"""

import math

import numpy as np
import pytest

from csc_baselines import POLICY_NAMES, make_policy
from csc_baselines import _greedy_kernels as kern
from csc_baselines.greedy import GreedyPolicy, candidate_plans, candidate_turn_rates
from csc_env.config import load_config
from csc_env.core import Simulation
from csc_env.experiment.missions import run_missions

from reference_greedy import (ReferenceGreedyPolicy, expected_uncertainty,
                              expected_uncertainty_cells, greedy_reference)

HIT, MISS = math.log(0.1 / 0.9), math.log(0.9 / 0.1)


def small(**overrides):
    return load_config("configs/small.yaml", overrides=overrides)


def sim_of(cfg, batch=1, seed=0):
    sim = Simulation(cfg, batch=batch)
    sim.reset(world_seeds=[seed + b for b in range(batch)])
    return sim


# ------------------------------------------------------------------ expected uncertainty
def test_expected_uncertainty_by_hand():
    # Q = 0 (P = 1/2), one look, s = 1: positive with prob 1/2 (Q' = ln(1/9)), negative with
    # 1/2 (Q' = ln 9): E[phi] = 9^-0.75 either way.
    assert kern.expected_uncertainty(0.0, 1, 1.0, HIT, MISS, 0.9, 0.1, 0.75) == \
        pytest.approx(9 ** -0.75, rel=1e-12)
    # two looks: k = 0 and k = 2 each with prob (0.01 + 0.81)/2 = 0.41 and |Q'| = 2 ln 9
    # (phi = 81^-0.75 = 1/27); k = 1 with prob 0.18 and Q' = 0 (phi = 1):
    # E = 0.82 / 27 + 0.18
    assert kern.expected_uncertainty(0.0, 2, 1.0, HIT, MISS, 0.9, 0.1, 0.75) == \
        pytest.approx(0.82 / 27 + 0.18, rel=1e-12)
    # consensus of a team of 4: one look moves Q by ln(9)/4; from Q = 0: E = 9^(-0.75/4)
    assert kern.expected_uncertainty(0.0, 1, 0.25, HIT, MISS, 0.9, 0.1, 0.75) == \
        pytest.approx(9 ** (-0.75 / 4), rel=1e-12)
    # no look: phi itself
    assert kern.expected_uncertainty(-1.3, 0, 0.25, HIT, MISS, 0.9, 0.1, 0.75) == \
        pytest.approx(math.exp(-0.75 * 1.3), rel=1e-15)


@pytest.mark.parametrize("n", [0, 1, 3, 7, 20, 60])
@pytest.mark.parametrize("log_odds", [-4.0, -0.3, 0.0, 0.5, 6.0])
def test_expected_uncertainty_equals_twin(n, log_odds):
    for s in (1.0, 1 / 16):
        ref = expected_uncertainty(log_odds, n, s, 0.9, 0.1, 0.75)
        assert kern.expected_uncertainty(log_odds, n, s, HIT, MISS, 0.9, 0.1, 0.75) == \
            pytest.approx(ref, rel=1e-10)
        # the twin's vectorised form (used by greedy_reference) agrees with its scalar form
        vec = expected_uncertainty_cells(np.array([log_odds, 0.0]), np.array([n, 0]), s,
                                         0.9, 0.1, 0.75)
        assert vec[0] == pytest.approx(ref, rel=1e-12) and vec[1] == 1.0


# ------------------------------------------------------------------ candidates, arguments
def test_candidates_straightest_first():
    np.testing.assert_allclose(candidate_turn_rates(5, 0.3), [0.0, -0.15, 0.15, -0.3, 0.3])
    np.testing.assert_allclose(candidate_turn_rates(1, 0.3), [0.0])
    np.testing.assert_allclose(candidate_turn_rates(3, 0.3), [0.0, -0.3, 0.3])


def test_turn_straight_plans():
    np.testing.assert_allclose(candidate_plans(3, 3, 0.3, "turn-straight"),
                               [[0, 0, 0], [-0.3, -0.3, -0.3], [0.3, 0.3, 0.3],
                                [-0.3, 0, 0], [0.3, 0, 0], [-0.3, -0.3, 0], [0.3, 0.3, 0]])
    np.testing.assert_allclose(candidate_plans(3, 2, 0.3), [[0, 0], [-0.3, -0.3], [0.3, 0.3]])


@pytest.mark.parametrize("kwargs, field", [({"paths": "spiral"}, "paths"),
                                           ({"horizon": 0}, "horizon"),
                                           ({"n_turns": 4}, "n_turns"),
                                           ({"n_turns": 0}, "n_turns"),
                                           ({"fallback": "x"}, "fallback")])
def test_bad_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        GreedyPolicy(**kwargs)


def test_registered():
    assert "greedy" in POLICY_NAMES
    assert isinstance(make_policy("greedy", small()), GreedyPolicy)


# ------------------------------------------------------------------ behaviour by hand
def test_turns_toward_the_uncertain_side():
    # one UAV per team; team 1 starts at (600, 0) heading 75 deg. Make everything east of
    # x = 600 m certain (|Q| = 20): only a left turn (u > 0, heading towards 90+ deg) keeps the
    # footprint over uncertain cells, and the sharpest left turn keeps it there most.
    cfg = small(**{"mission.design.team_sizes": [1, 1, 1, 1]})
    sim = sim_of(cfg)
    xc = (np.arange(sim.grid.nx) + 0.5) * sim.grid.dx
    sim.log_odds[0, 0][:, xc > 600] = 20.0
    sim.log_odds[0, 0][:, xc <= 600] = 0.0
    pol = GreedyPolicy(horizon=4, n_turns=5)
    u = pol.act(sim)
    assert u[0, 0] == pytest.approx(0.3)
    g = pol.last_gains[0, 0]  # order 0, -0.15, +0.15, -0.3, +0.3
    assert g[4] > g[2] > g[0] > g[1] > g[3]


def test_teammates_planned_looks_count():
    # two UAVs of team 1 at the same point and heading over a uniform Q = 0 map: the second
    # counts the first's chosen path, so that candidate is worth less to it than to the first
    cfg = small(**{"mission.design.team_sizes": [2, 1, 1, 1]})
    sim = sim_of(cfg)
    sim.log_odds[:] = 0.0
    sim.pos[0, 1] = sim.pos[0, 0] = (600.0, 500.0)
    sim.heading[0, :2] = 1.0
    pol = GreedyPolicy(horizon=4, n_turns=5)
    u = pol.act(sim)
    g0, g1 = pol.last_gains[0, 0], pol.last_gains[0, 1]
    c0 = int(np.argmax(g0))
    assert g1[c0] < g0[c0]
    # and it takes another path
    assert u[0, 1] != u[0, 0]


def test_never_reads_targets():
    cfg = small()
    a, b = sim_of(cfg), sim_of(cfg)
    b.target_id[:] = -1  # no targets at all
    b.target_id[0, 5:30, 5:30] = 0
    assert np.array_equal(GreedyPolicy().act(a), GreedyPolicy().act(b))


def test_lost_agent_turns_to_its_centroid():
    # team 1's UAV far outside S1 (top-right corner): no candidate path reaches
    # S1 within 4 steps, so it turns toward its Voronoi centroid like the gradient controller
    cfg = small(**{"mission.design.team_sizes": [1, 1, 1, 1]})
    sim = sim_of(cfg)
    sim.pos[0, 0] = (1900.0, 1900.0)
    sim.heading[0, 0] = 0.0  # east
    u = GreedyPolicy().act(sim)
    assert u[0, 0] == make_policy("gradient-exact", cfg).act(sim)[0, 0]
    # S1's centroid lies about 133 deg clockwise: a sharp right turn
    assert u[0, 0] == pytest.approx(-0.3)
    assert GreedyPolicy(fallback="straight").act(sim)[0, 0] == 0.0


# ------------------------------------------------------------------ the twin
def randomise(sim, rng):
    """Random maps (per map slot), positions over the whole region and headings."""
    sim.log_odds[:] = rng.normal(0.0, 2.0, sim.log_odds.shape)
    sim.log_odds[rng.random(sim.log_odds.shape) < 0.2] = 0.0  # some exactly uncertain cells
    sim.pos[:] = rng.uniform(0, 1, sim.pos.shape) * [sim.grid.width, sim.grid.height]
    sim.heading[:] = rng.uniform(-math.pi, math.pi, sim.heading.shape)


@pytest.mark.parametrize("overrides", [
    {},
    {"fusion.mode": "sum"},
    {"fusion.mode": "none"},                       # per-agent maps
    {"fusion.comm_range_m": 500.0},                # per-agent maps, consensus
    {"uav.boundary": "none"},
    {"mission.design.team_sizes": [4, 3, 1, 2]},
])
@pytest.mark.parametrize("horizon, n_turns, paths", [(4, 5, "constant"), (1, 3, "constant"),
                                                     (7, 9, "constant"),
                                                     (5, 3, "turn-straight")])
def test_actions_equal_twin_on_random_maps(overrides, horizon, n_turns, paths):
    cfg = small(**overrides)
    rng = np.random.default_rng([horizon, n_turns, len(paths), len(str(overrides))])
    for segregated in (True, False):
        sim = Simulation(cfg, batch=2, segregated=segregated)
        sim.reset(world_seeds=[3, 4])
        for _ in range(3):
            randomise(sim, rng)
            sim.k = int(rng.integers(0, sim.n_steps))
            pol = GreedyPolicy(horizon, n_turns, paths=paths)
            u = pol.act(sim)
            u_ref, g_ref = greedy_reference(sim, horizon, n_turns, paths)
            np.testing.assert_allclose(pol.last_gains, g_ref, rtol=1e-9, atol=1e-12)
            lost = (g_ref == 0.0).all(axis=-1)
            np.testing.assert_array_equal(u[~lost], u_ref[~lost])


def test_horizon_truncated_at_the_end_of_the_mission():
    # one step left: a 4-step plan scores one step of looks, like a 1-step plan
    cfg = small()
    sim = sim_of(cfg)
    sim.k = sim.n_steps - 1
    a, b = GreedyPolicy(horizon=4), GreedyPolicy(horizon=1)
    a.act(sim), b.act(sim)
    np.testing.assert_array_equal(a.last_gains, b.last_gains)


@pytest.mark.parametrize("overrides, segregated, kwargs", [
    ({}, True, {}), ({}, False, {}), ({"fusion.mode": "none"}, True, {}),
    ({"mission.duration_s": 25.0}, True, {"horizon": 6, "paths": "turn-straight"})])
def test_missions_equal_twin(overrides, segregated, kwargs):
    cfg = small(**overrides)
    seeds = [11, 12]
    fast = run_missions(cfg, GreedyPolicy(**kwargs), world_seeds=seeds, segregated=segregated)
    slow = run_missions(cfg, ReferenceGreedyPolicy(**kwargs), world_seeds=seeds,
                        segregated=segregated)
    np.testing.assert_array_equal(fast.paths, slow.paths)
    for m_fast, m_slow in zip(fast.metrics, slow.metrics):
        assert m_fast.f2 == m_slow.f2


def test_missions_are_batch_invariant():
    # a mission flown alone or inside a batch is the same mission (scratch state per copy)
    cfg = small()
    batch = run_missions(cfg, GreedyPolicy(), world_seeds=[0, 1, 2], record_paths=True)
    alone = run_missions(cfg, GreedyPolicy(), world_seeds=[2], sensor_seeds=[2],
                         record_paths=True)
    np.testing.assert_array_equal(batch.paths[2], alone.paths[0])
    assert batch.metrics[2].f2 == alone.metrics[0].f2


def test_settings_from_the_config():
    cfg = small(**{"controller.greedy_horizon": 3, "controller.greedy_turns": 7,
                   "controller.greedy_paths": "turn-straight",
                   "controller.greedy_fallback": "straight"})
    pol = make_policy("greedy", cfg)
    assert (pol.horizon, pol.n_turns, pol.paths, pol.fallback) == \
        (3, 7, "turn-straight", "straight")
    from csc_env.config import ConfigError

    with pytest.raises(ConfigError, match="greedy_turns must be odd"):
        small(**{"controller.greedy_turns": 4})
