"""The fast core held equal to its plain reference twins (tests/reference.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import reference as ref
from csc_env.config import load_config
from csc_env.core import Simulation, models
from csc_env.core.kinematics import unicycle_step
from csc_env.core.rng import agent_stream, cell_uniform, uniform01
from csc_env.core.voronoi import voronoi_moments_bruteforce
from csc_env.envs.observation import ObservationBuilder

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def small(**overrides):
    return load_config(CONFIGS / "small.yaml", overrides=overrides)


def scatter(rng, sim, clustered):
    """Random positions over the region, or clustered so that footprints overlap."""
    g = sim.grid
    shape = (sim.batch, sim.n_agents)
    if clustered:
        c = rng.uniform(0.3, 0.7, size=(sim.batch, 1, 2)) * [g.width, g.height]
        pos = c + rng.normal(0.0, 60.0, size=shape + (2,))
        return np.clip(pos, 1.0, [g.width - 1.0, g.height - 1.0])
    return rng.uniform(0.0, 1.0, size=shape + (2,)) * [g.width, g.height]


# ----------------------------------------------------------------------------- hash
def test_counter_uniform_matches_python_integers():
    rng = np.random.default_rng(1)
    for _ in range(300):
        key = int(rng.integers(0, 2**63)) * 2 + int(rng.integers(0, 2))
        step, agent, cell = (int(v) for v in rng.integers(0, 2**20, size=3))
        fast = uniform01(np.uint64(key), step, agent, cell)
        assert fast == ref.uniform01(key, step, agent, cell)
        h = agent_stream(np.uint64(key), step, agent)
        assert cell_uniform(np.uint64(h), cell) == fast


def test_look_increment_probability_form_equals_log_odds_form():
    for p, q in [(0.9, 0.1), (0.8, 0.3), (0.95, 0.02)]:
        hit, miss = models.look_increments(p, q)
        assert ref.look_increment(1, p, q) == pytest.approx(hit, abs=1e-12)
        assert ref.look_increment(0, p, q) == pytest.approx(miss, abs=1e-12)
        # and from an arbitrary prior: the change of Q does not depend on P
        for prior in (0.07, 0.5, 0.93):
            dq = ref.log_odds(ref.bayes_update(prior, 1, p, q)) - ref.log_odds(prior)
            assert dq == pytest.approx(hit, abs=1e-9)


# ----------------------------------------------------------------------------- sensing + fusion
FUSION_CASES = [
    ("consensus", None, True), ("consensus", None, False), ("sum", None, True),
    ("consensus", 300.0, True), ("sum", 300.0, False), ("none", None, True),
]


@pytest.mark.parametrize("mode,comm,segregated", FUSION_CASES)
def test_sense_and_fuse_match_per_cell_reference(mode, comm, segregated):
    cfg = small(**{"fusion.mode": mode, "fusion.comm_range_m": comm,
                   "mission.segregated": segregated})
    sim = Simulation(cfg, batch=2)
    sim.reset(world_seeds=[3, 4], sensor_seeds=[11, 12])
    assert sim.shared == (comm is None and mode != "none")
    rng = np.random.default_rng(7)
    for k in range(4):
        sim.pos = scatter(rng, sim, clustered=k % 2 == 0)
        sim.heading = rng.uniform(-math.pi, math.pi, size=(sim.batch, sim.n_agents))
        before_q, before_f = sim.log_odds.copy(), sim.first_sight.copy()
        sim.step(rng.uniform(-0.5, 0.5, size=(sim.batch, sim.n_agents)))
        want = ref.reference_sense(sim, before_q, before_f)
        np.testing.assert_array_equal(sim.looks, want["looks"])
        np.testing.assert_array_equal(sim.first_sight, want["first_sight"])
        np.testing.assert_allclose(sim.log_odds, want["log_odds"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sim.phi, want["phi"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sim.team_phi_sum, want["team_phi_sum"], rtol=1e-12)
        before_q = sim.log_odds.copy()
    assert sim.looks.sum() > 0 and (sim.log_odds != sim.log_odds0[:, None]).any()


@pytest.mark.parametrize("mode", ["consensus", "sum"])
@pytest.mark.parametrize("segregated", [True, False])
def test_general_matrix_fusion_equals_fully_connected_fast_path(mode, segregated):
    """Finite R_c so large that all are neighbours: the (N x N) @ (N x cells) path per agent
    must equal the one shared map of the fast path."""
    base = {"fusion.mode": mode, "mission.segregated": segregated}
    fast = Simulation(small(**base, **{"fusion.comm_range_m": None}), batch=2)
    general = Simulation(small(**base, **{"fusion.comm_range_m": 1e6}), batch=2)
    assert fast.shared and not general.shared
    for s in (fast, general):
        s.reset(world_seeds=[5, 6], sensor_seeds=[1, 2])
    rng = np.random.default_rng(3)
    for _ in range(15):
        u = rng.uniform(-0.3, 0.3, size=(2, fast.n_agents))
        fast.step(u)
        general.step(u)
    np.testing.assert_array_equal(fast.pos, general.pos)
    lay = fast.layout
    for i in range(fast.n_agents):
        ix0, ix1, iy0, iy1 = lay.rects[lay.team_of_agent[i]]
        np.testing.assert_allclose(general.log_odds[:, i, iy0:iy1, ix0:ix1],
                                   fast.log_odds[:, 0, iy0:iy1, ix0:ix1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(general.phi[:, i, iy0:iy1, ix0:ix1],
                                   fast.phi[:, 0, iy0:iy1, ix0:ix1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(general.team_phi_sum, fast.team_phi_sum, rtol=1e-12)
    np.testing.assert_array_equal(general.first_sight, fast.first_sight)
    mf, cf = fast.voronoi_moments()
    mg, cg = general.voronoi_moments()
    np.testing.assert_allclose(mg, mf, rtol=1e-10)
    np.testing.assert_allclose(cg, cf, rtol=1e-10)
    assert fast.metrics(0).f2 == pytest.approx(general.metrics(0).f2, abs=1e-12)


# ----------------------------------------------------------------------------- Voronoi
def _check_voronoi(sim):
    lay = sim.layout
    want_owner = ref.voronoi_owner(sim.pos, sim.team_members, lay.team_sizes, lay.rects, sim.grid)
    np.testing.assert_array_equal(sim.voronoi_owner(), want_owner)
    phi = sim.phi

    def phi_of(b, i):
        return phi[b, sim.map_of_agent[i]]

    want_m, want_c = ref.voronoi_moments(want_owner, phi_of, sim.grid, sim.n_agents)
    mass, cen = sim.voronoi_moments()
    np.testing.assert_allclose(mass, want_m, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(cen, want_c, rtol=1e-11)
    # the brute-force kernel agrees too
    B, N = sim.batch, sim.n_agents
    out = [np.empty((B, N)) for _ in range(3)]
    voronoi_moments_bruteforce(sim.pos, sim.phi, sim.map_of_agent, sim.team_members,
                               lay.team_sizes, lay.rects, sim.grid.dx, sim.grid.dy, *out)
    np.testing.assert_allclose(mass, out[0] * sim.grid.cell_area, rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("segregated", [True, False])
@pytest.mark.parametrize("per_agent", [False, True])
def test_voronoi_envelope_matches_brute_force(segregated, per_agent):
    over = {"mission.segregated": segregated, "mission.design.team_sizes": [3, 4, 2, 5]}
    if per_agent:
        over["fusion.mode"] = "none"
    sim = Simulation(small(**over), batch=2)
    sim.reset(world_seeds=[1, 2])
    _check_voronoi(sim)  # start positions: agents on shared lines, many exact ties
    rng = np.random.default_rng(11)
    g = sim.grid
    for trial in range(12):
        u = rng.uniform(-0.3, 0.3, size=(sim.batch, sim.n_agents))
        sim.step(u)  # maps that differ from agent to agent
        if trial % 4 == 1:  # on a half-cell lattice: exact equidistant cells everywhere
            sim.pos = np.round(scatter(rng, sim, False) / (g.dx / 2)) * (g.dx / 2)
        elif trial % 4 == 2:  # duplicates and shared x / shared y
            pos = scatter(rng, sim, False)
            pos[:, 1::2, 0] = pos[:, 0:1, 0]
            pos[:, 2::3] = pos[:, 1:2]
            sim.pos = pos
        elif trial % 4 == 3:
            sim.pos = scatter(rng, sim, True)
        else:  # some agents outside the region (boundary "none" lets them fly out)
            pos = scatter(rng, sim, False)
            pos[:, ::3] = pos[:, ::3] * 1.6 - 0.3 * np.array([g.width, g.height])
            sim.pos = pos
        _check_voronoi(sim)


def test_voronoi_envelope_matches_brute_force_at_paper_scale():
    cfg = load_config(CONFIGS / "paper.yaml")
    for segregated in (True, False):
        sim = Simulation(cfg, batch=1, segregated=segregated, record=False)
        sim.reset()
        _check_voronoi(sim)
        rng = np.random.default_rng(0)
        sim.pos = scatter(rng, sim, False)
        _check_voronoi(sim)


# ----------------------------------------------------------------------------- kinematics
def test_compiled_kinematics_match_reference_and_numpy_model():
    rng = np.random.default_rng(5)
    W, H = 2000.0, 1500.0
    pos = rng.uniform(0, 1, size=(3, 40, 2)) * [W, H]
    pos[:, :10, 0] = rng.uniform(0, 20, size=(3, 10))  # near the left wall
    pos[:, 10:20, 1] = H - rng.uniform(0, 20, size=(3, 10))  # near the top
    pos[:, 20:25] = [W - 5.0, 3.0]  # a corner
    head = rng.uniform(-4, 4, size=(3, 40))
    u = rng.uniform(-1, 1, size=(3, 40))
    for reflect in (True, False):
        want = ref.unicycle_step(pos, head, 25.0, u, 1.0, 0.3, W, H, reflect)
        got = [np.empty_like(pos), np.empty_like(head), np.empty(head.shape, dtype=bool)]
        unicycle_step(pos, head, 25.0, u, 1.0, 0.3, W, H, reflect, *got)
        np_model = models.unicycle_step(pos, head, 25.0, u, 1.0, 0.3, W, H,
                                        "reflect" if reflect else "none")
        for a, b, c in zip(got, want, np_model):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
            np.testing.assert_allclose(c, b, rtol=0, atol=1e-9)
        if reflect:
            assert got[2].sum() > 10
            assert (got[0] >= 0).all() and (got[0] <= [W, H]).all()


# ----------------------------------------------------------------------------- observations
@pytest.mark.parametrize("mode,comm,segregated", [("consensus", None, True),
                                                   ("consensus", 250.0, False),
                                                   ("none", None, True)])
def test_observations_match_per_sample_reference(mode, comm, segregated):
    cfg = small(**{"fusion.mode": mode, "fusion.comm_range_m": comm,
                   "mission.segregated": segregated, "env.obs_window": 11,
                   "env.obs_coarse": 4})
    sim = Simulation(cfg, batch=2)
    sim.reset(world_seeds=[8, 9])
    rng = np.random.default_rng(2)
    builder = ObservationBuilder(sim, cfg.env, speed_max=cfg.bounds.speed_m_s[1])
    for _ in range(6):
        sim.step(rng.uniform(-0.3, 0.3, size=(2, sim.n_agents)))
    sim.pos[0, 0] = [3.0, 4.0]  # window mostly outside the region
    obs = builder.build()
    assert obs.shape == (2, sim.n_agents, builder.size) and obs.dtype == np.float32
    for b in range(2):
        for i in range(sim.n_agents):
            want = ref.observation(sim, b, i, 11, 4, cfg.bounds.speed_m_s[1])
            np.testing.assert_allclose(obs[b, i], want, rtol=0, atol=2e-6,
                                       err_msg=f"copy {b} agent {i}")
    again = np.zeros_like(obs)
    assert builder.build(out=again) is again
    np.testing.assert_array_equal(again, obs)


def _one_team_trials(team_sizes, seed, trials):
    """``(trial, sim, rng, pos)`` per trial: one team over the whole small region (not
    segregated), fresh random positions ``pos`` for the test to arrange and set."""
    sim = Simulation(small(**{"mission.segregated": False,
                              "mission.design.team_sizes": team_sizes}), batch=1)
    sim.reset()
    rng = np.random.default_rng(seed)
    for trial in range(trials):
        yield trial, sim, rng, scatter(rng, sim, False)


def test_voronoi_near_parallel_agents_match_brute_force():
    """Agents whose x differ by an ulp or a micrometre and whose y mirror each other about a
    row: distances equal up to rounding, so the owner flips cell by cell in the brute force
    (found by hypothesis); the envelope must reproduce it exactly."""
    for trial, sim, rng, pos in _one_team_trials([3, 3, 2, 2], seed=4, trials=40):
        g = sim.grid
        x0 = rng.uniform(0, g.width)
        yc = (rng.integers(0, g.ny) + 0.5) * g.dy
        h = rng.uniform(0.1, 60.0)
        gap = [0.0, 1e-12, 1e-9, 1e-6, 1e-3][trial % 5]
        for k in range(4):
            pos[0, k] = [np.nextafter(x0, np.inf) if k % 2 else x0 + k * gap,
                         yc + (h if k % 2 == 0 else -h) * (1 + 1e-16 * k)]
        sim.pos = pos
        _check_voronoi(sim)


def test_voronoi_agents_equidistant_from_a_cell_match_brute_force():
    """Several agents equidistant from one cell centre: four turned by quarter turns about it
    (its float distances tie exactly, as in the symmetric start hypothesis found), or on a
    circle about it (distances a few ulps apart). The hull's drop test works on rounded line
    constants and once dropped a middle line that is nearest there by an ulp; the envelope
    must give the cell to the agent the brute force picks, lower index on exact ties."""
    for trial, sim, rng, pos in _one_team_trials([2, 2, 2, 2], seed=9, trials=60):
        g = sim.grid
        c = (rng.integers(1, [g.nx - 1, g.ny - 1]) + 0.5) * [g.dx, g.dy]
        k = 4 if trial % 2 else int(rng.integers(3, 7))
        if trial % 2:  # quarter turns of one point about the cell centre
            p = rng.uniform(-1.0, 1.0, size=2) * 4 * g.dx
            ring = [p]
            for _ in range(3):
                ring.append(np.array([-ring[-1][1], ring[-1][0]]))
            ring = np.array(ring)
        else:  # k points on a circle about it
            a = rng.uniform(0.0, 2 * np.pi, size=k)
            ring = rng.uniform(0.5, 4.0) * g.dx * np.stack([np.cos(a), np.sin(a)], axis=-1)
        pos[0, :k] = c + ring[rng.permutation(k)]
        sim.pos = pos
        _check_voronoi(sim)
