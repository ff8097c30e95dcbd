"""Numbers of the core worked out by hand (docs/model.md §3-8)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import reference as ref
from csc_env.config import load_config
from csc_env.core import (Grid, Simulation, World, consensus_weights, make_layout,
                          neighbour_graph)
from csc_env.envs.task import SearchTask

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
LN9 = math.log(9.0)


def small(**overrides):
    return load_config(CONFIGS / "small.yaml", overrides=overrides)


# ----------------------------------------------------------------------------- layout
def test_table4_sub_areas_and_team_sizes():
    cfg = load_config(CONFIGS / "paper.yaml")
    grid = Grid.from_config(cfg)
    lay = make_layout(grid, cfg.mission.design, segregated=True)
    # (160, 112) cells of 50 m: 160*112*2500 m^2 = 44.8 km^2, 40*112 -> 11.2, 160*88 -> 35.2,
    # 40*88 -> 8.8
    np.testing.assert_allclose(lay.sub_area_km2(grid), [44.8, 11.2, 35.2, 8.8], rtol=1e-12)
    np.testing.assert_array_equal(lay.rects, [[0, 160, 0, 112], [160, 200, 0, 112],
                                              [0, 160, 112, 200], [160, 200, 112, 200]])
    assert lay.team_sizes.tolist() == [16, 14, 15, 9] and lay.n_agents == 54
    whole = make_layout(grid, cfg.mission.design, segregated=False)
    assert whole.team_sizes.tolist() == [54] and whole.sub_area_km2(grid).tolist() == [100.0]


def test_start_positions_and_headings_segregated():
    # small.yaml: 2 km x 2 km, split (24, 20) cells of 50 m -> x = 1200 m, y = 1000 m;
    # two agents per team at fractions 1/4 and 3/4 of the start edge; psi0 = 30 deg
    cfg = small()
    lay = make_layout(Grid.from_config(cfg), cfg.mission.design, segregated=True)
    want = [
        (300, 0), (900, 0),          # S1 [0,1200]x[0,1000], bottom edge
        (2000, 250), (2000, 750),    # S2 [1200,2000]x[0,1000], right edge
        (300, 2000), (900, 2000),    # S3 [0,1200]x[1000,2000], top edge
        (1200, 1250), (1200, 1750),  # S4 [1200,2000]x[1000,2000], left edge
    ]
    np.testing.assert_allclose(lay.start_pos, want, atol=1e-9)
    heads = np.rad2deg(lay.start_heading)
    np.testing.assert_allclose(np.mod(heads, 360), [75, 75, 165, 165, 255, 255, 345, 345],
                               atol=1e-9)
    assert lay.team_of_agent.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]


def test_start_positions_and_headings_not_segregated():
    cfg = small()
    lay = make_layout(Grid.from_config(cfg), cfg.mission.design, segregated=False)
    # same four groups, on the four edges of the whole 2000 m x 2000 m region
    want = [(500, 0), (1500, 0), (2000, 500), (2000, 1500),
            (500, 2000), (1500, 2000), (0, 500), (0, 1500)]
    np.testing.assert_allclose(lay.start_pos, want, atol=1e-9)
    np.testing.assert_allclose(np.mod(np.rad2deg(lay.start_heading), 360),
                               [75, 75, 165, 165, 255, 255, 345, 345], atol=1e-9)
    assert lay.team_of_agent.tolist() == [0] * 8
    sim = Simulation(cfg, segregated=False)
    sim.reset()
    np.testing.assert_allclose(sim.pos[0], want, atol=1e-9)


# ----------------------------------------------------------------------------- fusion weights
def test_consensus_weights_of_path_graphs():
    # path 0 - 1 - 2, N = 3: ends have n_i = 2 -> w_ii = 1 - 1/3; middle n_i = 3 -> 1 - 2/3
    adj3 = neighbour_graph(np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]]), 150.0)
    np.testing.assert_array_equal(adj3, [[1, 1, 0], [1, 1, 1], [0, 1, 1]])
    np.testing.assert_allclose(consensus_weights(adj3),
                               [[2 / 3, 1 / 3, 0], [1 / 3, 1 / 3, 1 / 3], [0, 1 / 3, 2 / 3]],
                               rtol=0, atol=1e-15)
    # path of 4, N = 4: ends 1 - 1/4, inner 1 - 2/4
    adj4 = neighbour_graph(np.array([[0.0, 0], [0, 100], [0, 200], [0, 300]]), 100.0)
    np.testing.assert_allclose(consensus_weights(adj4),
                               [[3 / 4, 1 / 4, 0, 0], [1 / 4, 1 / 2, 1 / 4, 0],
                                [0, 1 / 4, 1 / 2, 1 / 4], [0, 0, 1 / 4, 3 / 4]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(consensus_weights(adj4), ref.consensus_weights(adj4.tolist()))
    # unlimited range: all ones, w = 1/N everywhere
    full = neighbour_graph(np.zeros((5, 2)), None)
    np.testing.assert_allclose(consensus_weights(full), np.full((5, 5), 0.2))


# ----------------------------------------------------------------------------- one look
def _one_look_sim(mode, team0=3, altitude=None, cell=(10, 10), corner=False):
    over = {"fusion.mode": mode, "mission.design.team_sizes": [team0, 2, 2, 2]}
    if altitude is not None:
        over["uav.altitude_m"] = altitude
    cfg = small(**over)
    sim = Simulation(cfg)
    sim.reset(world_seeds=[4], sensor_seeds=[9])
    g = sim.grid
    iy, ix = cell
    cx, cy = (ix + 0.5) * g.dx, (iy + 0.5) * g.dy
    if corner:
        cx, cy = ix * g.dx, iy * g.dy
    v = sim.speed * sim.dt
    # every other agent sits in a sub-area that is not its own: it observes nothing
    pos = np.array(sim.pos[0])
    s2 = [1600.0, 500.0]  # in S2
    s1 = [300.0, 300.0]  # in S1
    for i in range(sim.n_agents):
        pos[i] = s2 if sim.layout.team_of_agent[i] == 0 else s1
    pos[0] = [cx - v, cy]  # flies east by v dt onto the point (exactly, in floats)
    sim.pos = pos[None].copy()
    sim.heading = np.zeros((1, sim.n_agents))
    return sim, (cx, cy)


@pytest.mark.parametrize("mode,divisor", [("consensus", 3), ("sum", 1), ("none", 1)])
def test_log_odds_increment_of_one_look(mode, divisor):
    """One agent of a team of 3 looks once: each cell of its footprint moves by -ln 9 / N
    (Z = 1) or +ln 9 / N (Z = 0) under consensus, +-ln 9 with sum or no fusion (p=.9, q=.1)."""
    sim, (cx, cy) = _one_look_sim(mode)
    q0 = sim.agent_log_odds(0, 0).copy()
    sim.step(np.zeros((1, sim.n_agents)))
    np.testing.assert_allclose(sim.pos[0, 0], [cx, cy], atol=0)
    q1 = sim.agent_log_odds(0, 0)
    changed = np.argwhere(q1 != q0)
    assert len(changed) == sim.looks[0, 0] == 21  # R_s = 300 tan .4 = 126.8 m = 2.54 cells
    assert sim.looks[0, 1:].sum() == 0
    key = int(sim.keys[0])
    signs = []
    for iy, ix in changed:
        target = sim.target_id[0, iy, ix] >= 0
        z = ref.uniform01(key, 1, 0, iy * sim.grid.nx + ix) < (0.9 if target else 0.1)
        want = (-LN9 if z else LN9) / divisor
        assert q1[iy, ix] - q0[iy, ix] == pytest.approx(want, abs=1e-12)
        signs.append(z)
    assert 0 < sum(signs) < len(signs)  # both increments occur (3 of the 21 looks give Z = 1)


@pytest.mark.parametrize("radius_cells,corner,count", [
    (1.0, False, 5), (1.5, False, 9), (2.0, False, 13), (2.5, False, 21), (3.0, False, 29),
    (0.9, False, 1), (1.0, True, 4), (1.6, True, 12),
])
def test_footprint_cell_count(radius_cells, corner, count):
    """Cell centres within R of a cell centre: R=1 -> 5 (the plus), 1.5 -> 9 (3x3), 2 -> 13,
    2.5 -> 21, 3 -> 29 (lattice points with i^2 + j^2 <= R^2); of a cell corner: R=1 -> 4,
    R=1.6 -> 12 (centres at (+-.5, +-.5) and (+-1.5, +-.5), (+-.5, +-1.5))."""
    r_m = radius_cells * 50.0 * (1 + 1e-9)  # just above, so boundary cells count
    sim, _ = _one_look_sim("consensus", altitude=r_m / math.tan(0.4), corner=corner)
    sim.step(np.zeros((1, sim.n_agents)))
    assert sim.looks[0, 0] == count


# ----------------------------------------------------------------------------- boundary
def test_reflect_mirrors_heading_off_walls():
    cfg = small(**{"uav.boundary": "reflect"})
    sim = Simulation(cfg)
    sim.reset()
    W = sim.grid.width
    v = sim.speed  # 25 m/s, dt = 1 s
    pos = np.array(sim.pos)
    head = np.zeros((1, sim.n_agents))
    pos[0, 0], head[0, 0] = [W - 10.0, 500.0], 0.0  # east into the right wall -> west
    pos[0, 1], head[0, 1] = [W - 10.0, 500.0], math.radians(30)  # -> 150 deg
    pos[0, 2], head[0, 2] = [700.0, 5.0], math.radians(-60)  # into the bottom -> +60 deg
    pos[0, 3], head[0, 3] = [5.0, 5.0], math.radians(-135)  # into the corner -> +45 deg
    pos[0, 4], head[0, 4] = [1000.0, 1000.0], math.radians(10)  # free flight
    sim.pos, sim.heading = pos, head
    refl = sim.step(np.zeros((1, sim.n_agents)))
    assert refl[0, :5].tolist() == [True, True, True, True, False]
    np.testing.assert_allclose(sim.pos[0, 0], [W - 10 - v, 500.0], atol=1e-9)
    np.testing.assert_allclose(sim.heading[0, 0], -math.pi, atol=1e-12)  # pi wraps to -pi
    c, s = math.cos(math.radians(150)), math.sin(math.radians(150))
    np.testing.assert_allclose(sim.pos[0, 1], [W - 10 + v * c, 500 + v * s], atol=1e-9)
    np.testing.assert_allclose(sim.heading[0, 1], math.radians(150), atol=1e-12)
    np.testing.assert_allclose(sim.heading[0, 2], math.radians(60), atol=1e-12)
    np.testing.assert_allclose(sim.pos[0, 2], [700 + v / 2, 5 + v * math.sqrt(3) / 2], atol=1e-9)
    np.testing.assert_allclose(sim.heading[0, 3], math.radians(45), atol=1e-12)
    np.testing.assert_allclose(sim.pos[0, 4], [1000 + v * math.cos(math.radians(10)),
                                               1000 + v * math.sin(math.radians(10))], atol=1e-9)
    assert sim.reflections[0, :5].tolist() == [1, 1, 1, 1, 0]
    # boundary "none": flies on out of the region
    sim2 = Simulation(small(**{"uav.boundary": "none"}))
    sim2.reset()
    sim2.pos, sim2.heading = pos.copy(), head.copy()
    assert not sim2.step(np.zeros((1, sim.n_agents))).any()
    assert sim2.pos[0, 0, 0] == pytest.approx(W + 15.0)


def test_turn_rate_clipped_to_psi_dot_max():
    sim = Simulation(small())
    sim.reset()
    h0 = sim.heading.copy()
    u = np.full((1, sim.n_agents), 5.0)
    u[0, 1] = -5.0
    u[0, 2] = 0.1
    sim.step(u)
    d = np.angle(np.exp(1j * (sim.heading - h0)))[0]
    np.testing.assert_allclose(d[[0, 1, 2]], [0.3, -0.3, 0.1], atol=1e-12)


# ----------------------------------------------------------------------------- metrics
def test_metrics_by_hand_on_a_4x4_world():
    """4 x 4 cells split at (2, 2): four 2 x 2 sub-areas, prior 0.5 (Q = 0, phi = 1)."""
    cfg = load_config(CONFIGS / "small.yaml", overrides={
        "region.width_m": 200.0, "region.height_m": 200.0,
        "bounds.n_cx": [1, 3], "bounds.n_cy": [1, 3], "bounds.team_size": [1, 4],
        "mission.design.n_cx": 2, "mission.design.n_cy": 2,
        "mission.design.team_sizes": [1, 1, 1, 1], "uncertainty.k_phi": 0.5,
        "prior.n_targets": 3})
    grid = Grid.from_config(cfg)
    world = World.from_arrays(grid, np.full((4, 4), 0.5), np.array([[0, 0], [2, 0], [3, 3]]))
    sim = Simulation(cfg)
    sim.reset(worlds=[world])
    Q = np.zeros((4, 4))
    Q[0:2, 0:2] = LN9         # S1: P = 0.1, phi = 9^-1/2 = 1/3          -> ratio 1/3
    # S2 untouched                                                      -> ratio 1
    Q[2, 0:2] = -2 * LN9      # S3: two cells P = 81/82, phi = 1/9       -> ratio 5/9
    Q[2:4, 2:4] = 2 * LN9     # S4: phi = 1/9                            -> ratio 1/9
    sim.log_odds[0, 0] = Q
    sim.phi[0, 0] = np.exp(-0.5 * np.abs(Q))
    sim.first_sight[0] = [3, -1, 5]
    m = sim.metrics(0)
    np.testing.assert_allclose(m.ratio, [1 / 3, 1, 5 / 9, 1 / 9], rtol=1e-12)
    # q_Si = (1 - ratio) * 4/16
    np.testing.assert_allclose(m.q, [1 / 6, 0, 1 / 9, 2 / 9], rtol=1e-12, atol=1e-15)
    assert m.f2 == pytest.approx(1 / 2, rel=1e-12)
    assert m.g1 == pytest.approx((1 / 3 + 1 + 5 / 9 + 1 / 9) / 4 - 0.5, abs=1e-12)
    assert m.g1 == pytest.approx(0.0, abs=1e-12)
    assert m.detected_sighting == 2 and m.n_targets == 3
    assert m.g2 == pytest.approx(0.6 - 2 / 3)
    assert m.detected_belief == 1  # target (2, 0) has P = 81/82 >= 0.9
    assert m.false_belief == 1     # cell (2, 1) too, without a target
    np.testing.assert_allclose(m.first_detection_s, [3.0, np.nan, 5.0])
    assert m.f1 == 4 and m.feasible == (m.g1 <= 0)  # g2 < 0; g1 is 0 up to rounding
    # every copy's q_Si at once (what evolution strategies score a population by)
    np.testing.assert_allclose(sim.removed(), [[1 / 6, 0, 1 / 9, 2 / 9]], rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------- f2 = returns
@pytest.mark.parametrize("segregated", [True, False])
def test_f2_equals_sum_of_team_returns(segregated):
    cfg = small(**{"mission.segregated": segregated})
    sim = Simulation(cfg, batch=2)
    sim.reset(world_seeds=[2, 3])
    task = SearchTask(sim, cfg.env.reward)
    task.reset()
    solo_cfg = cfg.env.reward.model_copy(update={"team_credit": 0.0})
    sim_b = Simulation(cfg, batch=2)
    sim_b.reset(world_seeds=[2, 3])
    solo = SearchTask(sim_b, solo_cfg)
    solo.reset()
    rng = np.random.default_rng(0)
    ret = np.zeros((2, sim.n_agents))
    ret_solo = np.zeros((2, sim.n_agents))
    det = np.zeros((2, sim.n_agents))
    outside = np.zeros((2, sim.n_agents))
    while not sim.done:
        u = rng.uniform(-0.3, 0.3, size=(2, sim.n_agents))
        sim.step(u)
        sim_b.step(u)
        total, terms = task.rewards()
        ret += total
        det += terms["detection"]
        outside += terms["outside"]
        ret_solo += solo.rewards()[0]
    team = sim.layout.team_of_agent
    # detection term: each agent counts the targets of its team's sub-area sighted by the end
    for b in range(2):
        for i in range(sim.n_agents):
            ix0, ix1, iy0, iy1 = sim.layout.rects[team[i]]
            n = sum(1 for k, (iy, ix) in enumerate(sim.worlds[b].targets)
                    if sim.first_sight[b, k] >= 0 and ix0 <= ix < ix1 and iy0 <= iy < iy1)
            assert det[b, i] == n
    assert det.sum() > 0
    assert (outside <= 0).all() and (outside >= -sim.n_steps).all()
    for b in range(2):
        m = sim.metrics(b)
        assert m.f2 > 0.05
        np.testing.assert_allclose(sim.removed()[b], m.q, rtol=1e-12)
        for t in range(sim.n_teams):
            members = np.flatnonzero(team == t)
            np.testing.assert_allclose(ret[b, members], m.q[t], rtol=1e-9)
            # individual credit: the shares of a team add up to the team's return
            assert ret_solo[b, members].sum() == pytest.approx(m.q[t], rel=1e-9)
        first = [np.flatnonzero(team == t)[0] for t in range(sim.n_teams)]
        assert ret[b, first].sum() == pytest.approx(m.f2, rel=1e-9)


def test_bad_turn_rates_name_the_agent_and_leave_the_state_alone():
    sim = Simulation(small(), batch=2)
    sim.reset()
    pos, head = sim.pos.copy(), sim.heading.copy()
    u = np.zeros((2, sim.n_agents))
    u[1, 5] = np.nan
    with pytest.raises(ValueError, match="agent 5 of copy 1"):
        sim.step(u)
    with pytest.raises(ValueError, match="expected shape"):
        sim.step(np.zeros((2, sim.n_agents + 1)))
    np.testing.assert_array_equal(sim.pos, pos)
    np.testing.assert_array_equal(sim.heading, head)
    assert sim.k == 0
    for _ in range(sim.n_steps):
        sim.step(np.zeros((2, sim.n_agents)))
    with pytest.raises(RuntimeError, match="mission is over"):
        sim.step(np.zeros((2, sim.n_agents)))


def test_reflect_along_a_wall_stays_inside_despite_rounding():
    """On the bottom wall flying west into the left wall: mirroring pi - psi alone rounds the
    new heading a hair below the x axis (y = -1e-14); the bottom wall mirrors it back."""
    from csc_env.core import models
    from csc_env.core.kinematics import unicycle_step

    pos = np.array([[[5.803323859868507, 0.0]]])
    head = np.array([[-3.1415926535897936]])
    u = np.zeros((1, 1))
    out = [np.empty_like(pos), np.empty_like(head), np.empty(head.shape, dtype=bool)]
    unicycle_step(pos, head, 45.0, u, 1.0, 0.3, 150.0, 150.0, True, *out)
    for p, h, hit in (out, models.unicycle_step(pos, head, 45.0, u, 1.0, 0.3, 150.0, 150.0),
                      ref.unicycle_step(pos, head, 45.0, u, 1.0, 0.3, 150.0, 150.0, True)):
        assert hit[0, 0]
        assert 0.0 <= p[0, 0, 1] <= 150.0 and 0.0 <= p[0, 0, 0] <= 150.0
        np.testing.assert_allclose(p[0, 0], [5.803323859868507 + 45.0, 0.0], atol=1e-9)
        assert abs(math.sin(h[0, 0])) < 1e-12 and math.cos(h[0, 0]) > 0  # now flying east
