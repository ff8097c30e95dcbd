"""Scripted baselines: the lawnmower sweep and seeded random turn rates."""

import math

import numpy as np
import pytest

from csc_baselines import make_policy, POLICY_NAMES
from csc_baselines.gradient import GradientPolicy
from csc_baselines.lawnmower import LawnmowerPolicy, plan_sweep
from csc_baselines.random_policy import RandomPolicy
from csc_env.config import load_config
from csc_env.core import Simulation
from csc_env.experiment.missions import run_missions


def small(**overrides):
    return load_config("configs/small.yaml", overrides=overrides)


def observed_from_paths(sim, paths, b=0):
    """Reference: cells of its own domain whose centre lies within R_s of an agent (eq. 1)."""
    g, lay = sim.grid, sim.layout
    xs, ys = np.meshgrid(g.xs, g.ys)
    seen = np.zeros((g.ny, g.nx), dtype=bool)
    own = [lay.cell_team(g) == lay.team_of_agent[i] for i in range(sim.n_agents)]
    r2 = sim.footprint_radius ** 2
    for k in range(1, paths.shape[1]):  # no observation at t = 0
        for i in range(sim.n_agents):
            x, y = paths[b, k, i]
            seen |= own[i] & ((xs - x) ** 2 + (ys - y) ** 2 <= r2)
    return seen


# ------------------------------------------------------------------ lawnmower
def test_sweep_plan_small_world_by_hand():
    # S1 = [0, 1200] x [0, 1000] m, 2 UAVs starting on the bottom edge at x = 300 and 900:
    # vertical strips [0, 600] and [600, 1200]; R_s = 300 tan(0.4) = 126.8 m, so a 600 m strip
    # holds ceil(600 / 253.6) = 3 tracks, 200 m apart, the first 100 m from the strip's edge.
    cfg = small()
    sim = Simulation(cfg)
    sim.reset(world_seeds=[0])
    plan = plan_sweep(sim)
    r_s = 300 * math.tan(0.4)
    assert sim.footprint_radius == pytest.approx(r_s)
    np.testing.assert_allclose(plan.strip_rect[:2], [[0, 600, 0, 1000], [600, 1200, 0, 1000]])
    # S1, S3: 600 m strips -> 3 tracks; S2, S4 (start on a side edge): 500 m strips -> 2
    np.testing.assert_array_equal(plan.n_tracks, [3, 3, 2, 2, 3, 3, 2, 2])
    np.testing.assert_allclose(plan.spacing[:2], 200.0)
    np.testing.assert_allclose(plan.along[:2], [[0, 1], [0, 1]])   # away from the bottom edge
    np.testing.assert_allclose(plan.inset[:2], r_s)
    # team 2 starts on the right edge of S2 = [1200, 2000] x [0, 1000]: horizontal strips,
    # tracks flown toward -x; 500 m strips -> 2 tracks of spacing 250 <= 2 R_s
    np.testing.assert_allclose(plan.strip_rect[2:4], [[1200, 2000, 0, 500], [1200, 2000, 500, 1000]])
    np.testing.assert_allclose(plan.along[2:4], [[-1, 0], [-1, 0]])
    np.testing.assert_allclose(plan.spacing[2:4], 250.0)
    assert np.all(plan.spacing <= 2 * r_s + 1e-9)
    # first leg of agent 0: x = 100, from y = R_s up to y = 1000 - R_s
    a, b = plan.track_ends(np.zeros(sim.n_agents, dtype=np.int64))
    np.testing.assert_allclose(a[0], [100, r_s])
    np.testing.assert_allclose(b[0], [100, 1000 - r_s])
    # legs run 0, 1, 2, 2, 1, 0, 0, ... alternating direction
    a3, b3 = plan.track_ends(np.full(sim.n_agents, 3, dtype=np.int64))
    np.testing.assert_allclose(a3[0], [500, 1000 - r_s])
    np.testing.assert_allclose(b3[0], [500, r_s])


def test_sweep_strips_tile_every_domain():
    for name in ("small", "paper"):
        cfg = load_config(f"configs/{name}.yaml")
        for seg in (True, False):
            sim = Simulation(cfg, segregated=seg)
            sim.reset(world_seeds=[0])
            plan = plan_sweep(sim)
            lay, g = sim.layout, sim.grid
            for t in range(lay.n_teams):
                idx = lay.team_members[t][lay.team_members[t] >= 0]
                ix0, ix1, iy0, iy1 = lay.rects[t]
                r = plan.strip_rect[idx]
                area = ((r[:, 1] - r[:, 0]) * (r[:, 3] - r[:, 2])).sum()
                assert area == pytest.approx((ix1 - ix0) * (iy1 - iy0) * g.cell_area)
                assert np.all(r[:, 0] >= ix0 * g.dx - 1e-9) and np.all(r[:, 1] <= ix1 * g.dx + 1e-9)
                assert np.all(r[:, 2] >= iy0 * g.dy - 1e-9) and np.all(r[:, 3] <= iy1 * g.dy + 1e-9)
            assert np.all(plan.spacing <= 2 * sim.footprint_radius + 1e-9)


@pytest.mark.parametrize("seg", [True, False])
def test_lawnmower_covers_its_strips_within_turn_limits(seg):
    # a long mission in the small world: 240 s at 25 m/s. q = 0.2 makes the two look
    # increments ln(2/9) and ln(8) incommensurable, so a cell's log-odds differ from the prior
    # exactly when it was observed; that set must equal the reference computed from the paths.
    cfg = small(**{"mission.duration_s": 240.0, "sensor.p_false_alarm": 0.2})
    pol = LawnmowerPolicy()
    sim = Simulation(cfg, segregated=seg)
    sim.reset(world_seeds=[3])
    pol.reset(sim, seed=0)
    umax = cfg.uav.turn_rate_max_rad_s
    r_turn = sim.speed / umax  # 83.3 m
    paths = [sim.pos.copy()]
    while not sim.done:
        u = pol.act(sim)
        assert np.all(np.abs(u) <= umax + 1e-12)  # never beyond psi_dot_max
        sim.step(u)
        paths.append(sim.pos.copy())
    paths = np.stack(paths, axis=1)  # (B, K+1, N, 2)
    observed = sim.log_odds[0, 0] != sim.log_odds0[0]
    np.testing.assert_array_equal(observed, observed_from_paths(sim, paths))
    # each team's domain is (almost) all observed
    lay, g = sim.layout, sim.grid
    for t, (ix0, ix1, iy0, iy1) in enumerate(lay.rects):
        frac = observed[iy0:iy1, ix0:ix1].mean()
        assert frac >= 0.97, f"team {t}: only {frac:.3f} of its sub-area observed"
    # within its own sub-area up to one turn radius
    rect = lay.rects[lay.team_of_agent].astype(float) * [g.dx, g.dx, g.dy, g.dy]
    p = paths[0]
    out = np.maximum.reduce([rect[:, 0] - p[..., 0], p[..., 0] - rect[:, 1],
                             rect[:, 2] - p[..., 1], p[..., 1] - rect[:, 3]])
    assert out.max() <= r_turn
    assert sim.reflections.sum() == 0


def test_lawnmower_paper_scale_stays_in_subareas_and_covers():
    # the Table 4 mission: r_turn = 72.66 / 0.3 = 242 m; every UAV stays inside its sub-area
    # up to r_turn and the sweep observes most of the region in 120 s
    cfg = load_config("configs/paper.yaml")
    res = run_missions(cfg, LawnmowerPolicy(), world_seeds=[0])
    sim = res.sim
    lay, g = sim.layout, sim.grid
    rect = lay.rects[lay.team_of_agent].astype(float) * [g.dx, g.dx, g.dy, g.dy]
    p = res.paths[0]
    out = np.maximum.reduce([rect[:, 0] - p[..., 0], p[..., 0] - rect[:, 1],
                             rect[:, 2] - p[..., 1], p[..., 1] - rect[:, 3]])
    assert out.max() <= sim.speed / cfg.uav.turn_rate_max_rad_s
    # turn rates implied by the recorded headings never exceed psi_dot_max
    dpsi = np.angle(np.exp(1j * np.diff(res.headings[0], axis=0)))
    assert np.abs(dpsi).max() <= cfg.uav.turn_rate_max_rad_s * sim.dt + 1e-9
    assert res.metrics[0].detected_sighting >= 0.9 * res.metrics[0].n_targets


def test_lawnmower_needs_reset():
    sim = Simulation(small())
    sim.reset(world_seeds=[0])
    with pytest.raises(RuntimeError, match="reset"):
        LawnmowerPolicy().act(sim)
    with pytest.raises(ValueError, match="lookahead_m"):
        LawnmowerPolicy(lookahead_m=0.0)


# ------------------------------------------------------------------ random
def _actions(seed, world_seeds, steps=5):
    cfg = small()
    sim = Simulation(cfg, batch=len(world_seeds))
    sim.reset(world_seeds=world_seeds, sensor_seeds=world_seeds)
    pol = RandomPolicy()
    pol.reset(sim, seed=seed)
    out = []
    for _ in range(steps):
        u = pol.act(sim)
        out.append(u)
        sim.step(u)
    return np.stack(out)


def test_random_policy_seeded():
    a = _actions(1, [0, 1])
    np.testing.assert_array_equal(a, _actions(1, [0, 1]))       # same seed, same actions
    assert not np.allclose(a, _actions(2, [0, 1]))              # another seed differs
    assert np.all(np.abs(a) <= 0.3) and a.std() > 0.1           # spread over [-0.3, 0.3]
    assert not np.allclose(a[:, 0], a[:, 1])                    # copies differ
    # a copy's actions do not depend on the batch it flies in
    np.testing.assert_array_equal(a[:, 1], _actions(1, [1])[:, 0])
    with pytest.raises(RuntimeError, match="reset"):
        sim = Simulation(small())
        sim.reset(world_seeds=[0])
        RandomPolicy().act(sim)
    with pytest.raises(ValueError, match="fraction"):
        RandomPolicy(fraction=1.5)


def test_missions_are_batch_invariant():
    # the same mission alone or in a batch gives the same metrics (every scripted policy)
    cfg = small()
    for name in ("gradient", "lawnmower", "random"):
        batch = run_missions(cfg, make_policy(name, cfg), world_seeds=[0, 1, 2], policy_seed=0,
                             record_paths=False)
        alone = run_missions(cfg, make_policy(name, cfg), world_seeds=[2], policy_seed=0,
                             record_paths=False)
        assert batch.metrics[2].f2 == alone.metrics[0].f2, name


def test_make_policy_names():
    cfg = small()
    assert isinstance(make_policy("gradient", cfg), GradientPolicy)
    assert make_policy("gradient-iter", cfg).solver == "gradient"
    assert isinstance(make_policy("lawnmower", cfg), LawnmowerPolicy)
    assert isinstance(make_policy("random", cfg), RandomPolicy)
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("zigzag", cfg)
    assert "lawnmower" in POLICY_NAMES and "random" in POLICY_NAMES


def test_scripted_policies_rank_as_expected_on_small_world():
    # Over 4 small worlds (segregated, consensus): both planned controllers remove more
    # uncertainty than random turning.
    cfg = small()
    seeds = [10, 11, 12, 13]
    f2 = {n: run_missions(cfg, make_policy(n, cfg), world_seeds=seeds, policy_seed=0,
                          record_paths=False).mean("f2")
          for n in ("gradient", "lawnmower", "random")}
    assert f2["gradient"] > f2["random"] and f2["lawnmower"] > f2["random"], f2
