"""Property tests of the core over random valid configs and random turn-rate sequences."""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reference as ref
from csc_env.config import load_config
from csc_env.core import Simulation, prob_from_log_odds

# CSC_HYPOTHESIS_EXAMPLES=500 for a longer local search; the default keeps the suite fast
SETTINGS = settings(max_examples=int(os.environ.get("CSC_HYPOTHESIS_EXAMPLES", "25")),
                    deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def configs(draw):
    nx = draw(st.integers(6, 16))
    ny = draw(st.integers(6, 16))
    cell = draw(st.sampled_from([25.0, 50.0]))
    seg = draw(st.booleans())
    mode = draw(st.sampled_from(["consensus", "sum", "none"]))
    comm = draw(st.sampled_from([None, None, 60.0, 300.0]))
    tree = {
        "region": {"width_m": nx * cell, "height_m": ny * cell, "cell_dx_m": cell,
                   "cell_dy_m": cell},
        "prior": {"n_bumps": draw(st.integers(1, 3)), "sigma_min_m": 50.0,
                  "sigma_max_m": 150.0, "n_targets": draw(st.integers(0, 6)),
                  "p_floor": 0.2, "p_peak": draw(st.sampled_from([0.6, 0.95]))},
        "uav": {"altitude_m": draw(st.floats(40.0, 250.0)),
                "boundary": draw(st.sampled_from(["reflect", "reflect", "none"])),
                "turn_rate_max_rad_s": draw(st.sampled_from([0.3, 1.0]))},
        "sensor": {"p_detect": draw(st.sampled_from([0.9, 0.7])),
                   "p_false_alarm": draw(st.sampled_from([0.1, 0.3]))},
        "fusion": {"mode": mode, "comm_range_m": comm},
        "uncertainty": {"k_phi": draw(st.sampled_from([0.3, 0.75, 2.0]))},
        "mission": {"duration_s": 8.0, "dt_s": 1.0, "segregated": seg,
                    "design": {"n_cx": draw(st.integers(1, nx - 1)),
                               "n_cy": draw(st.integers(1, ny - 1)),
                               "team_sizes": draw(st.lists(st.integers(1, 3), min_size=4,
                                                           max_size=4)),
                               "psi0_deg": draw(st.floats(0.0, 90.0)),
                               "speed_m_s": draw(st.floats(5.0, 60.0))}},
        "bounds": {"n_cx": [1, nx - 1], "n_cy": [1, ny - 1], "team_size": [1, 3],
                   "speed_m_s": [5.0, 60.0]},
    }
    return load_config(tree)


def turn_rates(n_steps, batch, n_agents):
    return st.lists(st.lists(st.floats(-2.0, 2.0), min_size=batch * n_agents,
                             max_size=batch * n_agents), min_size=n_steps, max_size=n_steps)


def fly(cfg, us, batch=1, world_seeds=None, sensor_seeds=None):
    sim = Simulation(cfg, batch=batch)
    sim.reset(world_seeds=world_seeds, sensor_seeds=sensor_seeds)
    traj = [sim.pos.copy()]
    for u in us:
        sim.step(u)
        traj.append(sim.pos.copy())
    return sim, np.array(traj)


@SETTINGS
@given(cfg=configs(), data=st.data())
def test_invariants_over_random_configs_and_actions(cfg, data):
    sim = Simulation(cfg, batch=2)
    sim.reset(world_seeds=[data.draw(st.integers(0, 99)), 7], sensor_seeds=[1, 2])
    g = sim.grid
    raw = data.draw(turn_rates(sim.n_steps, 2, sim.n_agents))
    for row in raw:
        sim.step(np.array(row).reshape(2, sim.n_agents))
        for arr in (sim.pos, sim.heading, sim.log_odds, sim.phi, sim.team_phi_sum):
            assert np.all(np.isfinite(arr))
        # P = 1/(1 + e^Q) in (0, 1): P > 0 and 1 - P = 1/(1 + e^-Q) > 0, both evaluated
        # without cancellation (1 - P itself rounds to 0 in floats once Q < -37)
        q = sim.team_log_odds()
        assert np.all(prob_from_log_odds(q) > 0) and np.all(prob_from_log_odds(-q) > 0)
        p = sim.team_probability()
        assert np.all((p > 0) & (p <= 1))
        assert np.all((sim.phi > 0) & (sim.phi <= 1))
        if cfg.uav.boundary == "reflect":  # keeps every UAV inside the region
            assert np.all(sim.pos >= 0) and np.all(sim.pos[..., 0] <= g.width)
            assert np.all(sim.pos[..., 1] <= g.height)
        else:
            assert not sim.reflections.any()
        assert np.all((sim.heading >= -np.pi) & (sim.heading < np.pi))
        mass, cen = sim.voronoi_moments()
        assert np.all(np.isfinite(mass)) and np.all(mass >= 0)
        ok = mass > 0
        assert np.all(np.isfinite(cen[ok]))
        # the Voronoi envelope equals the brute force, ties included
        lay = sim.layout
        want = ref.voronoi_owner(sim.pos, sim.team_members, lay.team_sizes, lay.rects, g)
        np.testing.assert_array_equal(sim.voronoi_owner(), want)
    m = sim.metrics(0)
    # f2 = 1 - Phi(t_f) / Phi_O(0) with 0 < phi <= 1; it may be negative: a look that moves a
    # confident prior cell towards P = 1/2 raises its uncertainty
    lo = 1.0 - g.nx * g.ny / sim.region_phi_sum0[0]
    assert np.isfinite(m.f2) and lo - 1e-12 <= m.f2 <= 1 + 1e-12
    assert np.all(m.ratio >= 0)


@SETTINGS
@given(cfg=configs(), data=st.data())
def test_same_seeds_bit_identical_and_batch_equals_single_runs(cfg, data):
    B = 3
    ws = data.draw(st.lists(st.integers(0, 10**6), min_size=B, max_size=B))
    ss = data.draw(st.lists(st.integers(0, 10**6), min_size=B, max_size=B))
    raw = np.array(data.draw(turn_rates(cfg.mission.n_steps, B, cfg.n_agents)))
    us = raw.reshape(len(raw), B, cfg.n_agents)
    a, ta = fly(cfg, us, B, ws, ss)
    b, tb = fly(cfg, us, B, ws, ss)
    np.testing.assert_array_equal(ta, tb)
    for name in ("log_odds", "phi", "team_phi_sum", "first_sight", "heading", "looks"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # copy c of the batch == a single run with copy c's seeds, bit for bit
    for c in range(B):
        s, ts = fly(cfg, us[:, c:c + 1], 1, [ws[c]], [ss[c]])
        np.testing.assert_array_equal(ts[:, 0], ta[:, c])
        np.testing.assert_array_equal(s.log_odds[0], a.log_odds[c])
        np.testing.assert_array_equal(s.phi[0], a.phi[c])
        np.testing.assert_array_equal(s.team_phi_sum[0], a.team_phi_sum[c])
        np.testing.assert_array_equal(s.first_sight[0, :s.n_targets[0]],
                                      a.first_sight[c, :s.n_targets[0]])
        ma, ca = a.voronoi_moments()
        m1, c1 = s.voronoi_moments()
        np.testing.assert_array_equal(m1[0], ma[c])
        np.testing.assert_array_equal(c1[0], ca[c])
        one, many = s.metrics(0), a.metrics(c)
        assert one.f2 == many.f2
        np.testing.assert_array_equal(one.ratio, many.ratio)
        assert (one.g1, one.g2, one.detected_sighting, one.detected_belief, one.false_belief) == \
            (many.g1, many.g2, many.detected_sighting, many.detected_belief, many.false_belief)
