"""The paper's gradient controller (docs/model.md §7) against numbers worked out by hand.

Hand-built cases use configs/small.yaml: a 2 x 2 km region of 50 m cells split at
(n_cX, n_cY) = (24, 20), so S1 = [0, 1200] x [0, 1000] m, S2 = [1200, 2000] x [0, 1000],
S3 = [0, 1200] x [1000, 2000], S4 = [1200, 2000] x [1000, 2000]; dt = 1 s,
psi_dot_max = 0.3 rad/s.
"""

import math

import numpy as np
import pytest

from csc_baselines import make_policy
from csc_baselines.gradient import GradientPolicy, exact_turn_rate, gradient_turn_rate
from csc_env.config import load_config
from csc_env.core import Simulation
from csc_env.experiment.missions import run_missions

UMAX = 0.3


def small(**overrides):
    return load_config("configs/small.yaml", overrides=overrides)


def sim_of(cfg, batch=1):
    sim = Simulation(cfg, batch=batch)
    sim.reset(world_seeds=list(range(batch)))
    return sim


# ------------------------------------------------------------------ one agent per team
def test_single_agent_uniform_map_turns_to_subarea_centre():
    # one UAV per team; psi0 = 30 deg. Team 1 starts at the middle of S1's bottom edge,
    # (600, 0), heading 45 + 30 = 75 deg; S1's centre (600, 500) lies at 90 deg: error 15 deg.
    # Teams 2-4 likewise see their centres 15 deg to the left (165 -> 180, 255 -> 270, -15 -> 0).
    cfg = small(**{"mission.design.team_sizes": [1, 1, 1, 1]})
    sim = sim_of(cfg)
    np.testing.assert_allclose(sim.pos[0], [[600, 0], [2000, 500], [600, 2000], [1200, 1500]])
    sim.phi[:] = 1.0  # uniform map
    mass, centroid = sim.voronoi_moments()
    np.testing.assert_allclose(centroid[0], [[600, 500], [1600, 500], [600, 1500], [1600, 1500]])
    # A_i = cells x delta: S1 24 x 20 cells of 2500 m^2 = 1.2 km^2, S2 16 x 20, ...
    np.testing.assert_allclose(mass[0], [1.2e6, 0.8e6, 1.2e6, 0.8e6])
    for solver in ("exact", "gradient"):
        u = GradientPolicy(solver).act(sim)
        np.testing.assert_allclose(u[0], np.full(4, math.radians(15.0)), atol=1e-9)


@pytest.mark.parametrize("psi0, expected", [(0.0, UMAX), (90.0, -UMAX), (200.0, -UMAX)])
def test_turn_rate_is_clipped(psi0, expected):
    # psi0 = 0: headings 45/135/225/-45 deg, each 45 deg right of its centre: 0.785 rad/s
    # wanted, clipped to +0.3 (eq. 10); psi0 = 90: 45 deg left of it -> -0.3; psi0 = 200:
    # team 1 heads 245 deg, its centre lies at 90 deg: wrap(90 - 245) = -155 deg -> -0.3.
    cfg = small(**{"mission.design.team_sizes": [1, 1, 1, 1], "mission.design.psi0_deg": psi0})
    sim = sim_of(cfg)
    sim.phi[:] = 1.0
    for solver in ("exact", "gradient"):
        u = GradientPolicy(solver).act(sim)
        np.testing.assert_allclose(u[0], np.full(4, expected), atol=1e-9)


# ------------------------------------------------------------------ two agents, split map
def two_agent_sim(**extra):
    cfg = small(**{"mission.design.team_sizes": [2, 1, 1, 1], **extra})
    sim = sim_of(cfg)
    # team 1 at (300, 0) and (900, 0): the Voronoi border of S1 is x = 600 (cell edge, no ties)
    np.testing.assert_allclose(sim.pos[0, :2], [[300, 0], [900, 0]])
    sim.heading[0, :2] = math.pi / 2
    return sim


def test_two_agents_split_map_each_turns_to_its_half():
    sim = two_agent_sim()
    phi = sim.phi[0, 0]
    phi[:] = 0.0
    # agent 0's cell (x < 600): weight 1 on y < 500, 0.25 on 500 <= y < 1000
    phi[:10, :12] = 1.0
    phi[10:20, :12] = 0.25
    # agent 1's cell (600 <= x < 1200): weight only on x >= 900
    phi[:20, 18:24] = 1.0
    mass, c = sim.voronoi_moments()
    # agent 0: x = 300; y = (1 * 250 + 0.25 * 750) / 1.25 = 350
    np.testing.assert_allclose(c[0, 0], [300.0, 350.0])
    np.testing.assert_allclose(mass[0, 0], (120 * 1.0 + 120 * 0.25) * 2500.0)
    # agent 1: centre of [900, 1200] x [0, 1000] = (1050, 500)
    np.testing.assert_allclose(c[0, 1], [1050.0, 500.0])
    want1 = math.atan2(500.0, 150.0) - math.pi / 2  # -16.699 deg = -0.29145 rad, inside the clip
    assert -UMAX < want1 < -0.29
    for solver in ("exact", "gradient"):
        u = GradientPolicy(solver).act(sim)[0]
        assert u[0] == pytest.approx(0.0, abs=1e-9)  # straight at its centroid
        assert u[1] == pytest.approx(want1, abs=1e-9)


def test_per_agent_maps_each_agent_uses_its_own_map():
    # fusion "none": one map per agent. Agent 0's own map has weight only on x < 300 of its
    # cell; agent 1's map is uniform there. Agent 0 must use its own: centroid (150, 500),
    # bearing atan2(500, -150) = 106.70 deg from heading 90 -> +0.29145 rad/s. (With agent 1's
    # map it would be (300, 500), straight ahead, u = 0.)
    sim = two_agent_sim(**{"fusion.mode": "none"})
    assert not sim.shared and sim.phi.shape[1] == sim.n_agents
    sim.phi[0, 0, :, :] = 0.0
    sim.phi[0, 0, :20, :6] = 1.0
    sim.phi[0, 1, :, :] = 1.0
    _, c = sim.voronoi_moments()
    np.testing.assert_allclose(c[0, 0], [150.0, 500.0])
    np.testing.assert_allclose(c[0, 1], [900.0, 500.0])  # uniform over [600, 1200] x [0, 1000]
    want0 = math.atan2(500.0, -150.0) - math.pi / 2
    for solver in ("exact", "gradient"):
        u = GradientPolicy(solver).act(sim)[0]
        assert u[0] == pytest.approx(want0, abs=1e-9)
        assert u[1] == pytest.approx(0.0, abs=1e-9)


def test_empty_cell_and_zero_mass_fly_straight():
    sim = two_agent_sim()
    sim.phi[:] = 1.0
    sim.pos[0, 1] = sim.pos[0, 0]  # same place: ties go to agent 0, agent 1's cell is empty
    sim.heading[0, :2] = 0.3  # far from the bearing to any centroid
    mass, c = sim.voronoi_moments()
    assert mass[0, 1] == 0 and np.all(np.isnan(c[0, 1]))
    for solver in ("exact", "gradient"):
        u = GradientPolicy(solver).act(sim)[0]
        assert u[1] == 0.0 and u[0] != 0.0
    sim.phi[0, 0, :20, :24] = 0.0  # A_i = 0 for both agents of team 1
    for solver in ("exact", "gradient"):
        u = GradientPolicy(solver).act(sim)[0]
        assert u[0] == 0.0 and u[1] == 0.0
        assert np.all(u[2:] != 0.0)  # the other teams still steer


# ------------------------------------------------------------------ the two solvers agree
def test_solvers_agree_on_random_states():
    rng = np.random.default_rng(7)
    n = 20_000
    pos = rng.uniform(-5e3, 5e3, (n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    dist = 10 ** rng.uniform(0, 4, n)  # 1 m .. 10 km
    ang = rng.uniform(-np.pi, np.pi, n)
    centroid = pos + dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    err = (ang - heading + np.pi) % (2 * np.pi) - np.pi
    keep = np.abs(err) < np.pi - 1e-2  # at exactly +-pi the turn direction is a tie
    for dt, umax in ((1.0, 0.3), (0.5, 0.3), (2.0, 1.0), (1.0, 10.0)):
        for v in (40.0, 72.6563):
            ue = exact_turn_rate(pos, heading, centroid, dt, umax)
            ug = gradient_turn_rate(pos, heading, centroid, v, dt, umax)
            np.testing.assert_allclose(ug[keep], ue[keep], atol=1e-7)
            np.testing.assert_allclose(ue, np.clip(err / dt, -umax, umax), atol=1e-9)
    # NaN centroids (empty cells) -> 0 for both
    centroid[:10] = np.nan
    assert np.all(exact_turn_rate(pos, heading, centroid, 1.0, 0.3)[:10] == 0)
    assert np.all(gradient_turn_rate(pos, heading, centroid, 50.0, 1.0, 0.3)[:10] == 0)


def test_gradient_iterations_decrease_cost():
    # J(u)/A = ||mu + v dt e(psi + u dt) - C||^2: the solver's u (unclipped) is no worse than
    # any u on a fine grid over one turn (J's global minimum).
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 1000, (200, 2))
    heading = rng.uniform(-np.pi, np.pi, 200)
    centroid = rng.uniform(0, 1000, (200, 2))
    v, dt = 50.0, 1.0
    u = gradient_turn_rate(pos, heading, centroid, v, dt, turn_rate_max=1e9)
    grid = np.linspace(-np.pi, np.pi, 4001)

    def J(uu):
        th = heading[:, None] + uu * dt
        nx = pos[:, :1] + v * dt * np.cos(th) - centroid[:, :1]
        ny = pos[:, 1:] + v * dt * np.sin(th) - centroid[:, 1:]
        return nx ** 2 + ny ** 2

    assert np.all(J(u[:, None])[:, 0] <= J(grid[None, :]).min(1) + 1e-6)


def test_solvers_agree_over_whole_missions():
    cfg = small()
    seeds = [0, 1, 2]
    for seg in (True, False):
        a = run_missions(cfg, make_policy("gradient-exact", cfg), segregated=seg, world_seeds=seeds)
        b = run_missions(cfg, make_policy("gradient-iter", cfg), segregated=seg, world_seeds=seeds)
        np.testing.assert_allclose(a.paths, b.paths, atol=1e-6)
        np.testing.assert_allclose([m.f2 for m in a.metrics], [m.f2 for m in b.metrics],
                                   atol=1e-9)


def test_policy_from_config_and_bad_solver():
    cfg = small(**{"controller.solver": "gradient", "controller.gradient_iterations": 7})
    p = GradientPolicy.from_config(cfg)
    assert (p.solver, p.iterations) == ("gradient", 7)
    with pytest.raises(ValueError, match="solver"):
        GradientPolicy("newton")
    with pytest.raises(ValueError, match="gradient_step"):
        GradientPolicy("gradient", step=2.5)  # x <- x + 2.5 sin(err - x) does not converge
    with pytest.raises(ValueError, match="gradient_iterations"):
        GradientPolicy("gradient", iterations=0)


def test_gradient_mission_reduces_uncertainty_and_respects_clip():
    # whole small missions: every commanded |u| <= psi_dot_max, and the map's mean uncertainty
    # never rises (each look moves Q away from 0 in expectation; phi decreases on average)
    cfg = small()
    pol = GradientPolicy("exact")
    sim = Simulation(cfg, batch=2)
    sim.reset(world_seeds=[4, 5])
    pol.reset(sim, seed=0)
    umax = cfg.uav.turn_rate_max_rad_s
    while not sim.done:
        u = pol.act(sim)
        assert np.all(np.abs(u) <= umax + 1e-12)
        sim.step(u)
    for b in range(2):
        m = sim.metrics(b)
        assert m.f2 > 0.3


def test_controller_uses_only_its_teams_positions():
    # teams partition only their own sub-area among their own members: moving team 2's UAV
    # into the middle of S1 leaves team 1's Voronoi cell, centroid and command unchanged
    sim = two_agent_sim()
    sim.phi[:] = 1.0
    before_m, before_c = sim.voronoi_moments()
    u_before = GradientPolicy("exact").act(sim)[0, :2].copy()
    sim.pos[0, 2] = (450.0, 300.0)  # team 2's agent, now inside S1 between team 1's agents
    after_m, after_c = sim.voronoi_moments()
    np.testing.assert_array_equal(after_m[0, :2], before_m[0, :2])
    np.testing.assert_array_equal(after_c[0, :2], before_c[0, :2])
    np.testing.assert_array_equal(GradientPolicy("exact").act(sim)[0, :2], u_before)
    # team 2's own cell is still all of S2 (800 x 1000 m), centroid (1600, 500)
    np.testing.assert_allclose(after_c[0, 2], [1600.0, 500.0])
