"""Behaviour of the csc_v0 env: returns, seeding, truncation, observation contents, actions.

Numbers are worked out by hand in the comments, or come from the core driven directly (the
env must be a thin adapter: same seeds and turn rates, same maps).
"""

from __future__ import annotations

from pathlib import Path

import math
import warnings

import numpy as np
import pytest

import csc_env
from csc_env.config import load_config
from csc_env.core import Simulation, episode_seeds, make_world

SMALL = str(Path(__file__).resolve().parents[1] / "configs" / "small.yaml")


def _random_episode(env, seed, rng_seed=0):
    """Fly one episode with seeded random actions; returns (returns per agent, last infos)."""
    rng = np.random.default_rng(rng_seed)
    env.reset(seed=seed)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    infos = None
    while env.agents:
        acts = {a: rng.uniform(-1, 1, size=1).astype(np.float32) for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        for a, r in rew.items():
            returns[a] += r
    return returns, infos


# --------------------------------------------------------------------------- rewards
@pytest.mark.parametrize("overrides", [
    {},
    {"fusion.mode": "sum"},
    {"fusion.mode": "none"},
    {"fusion.comm_range_m": 400.0},
    {"mission.segregated": False},
    {"mission.segregated": False, "fusion.mode": "sum", "fusion.comm_range_m": 400.0},
], ids=["consensus", "sum", "none", "consensus-range", "noseg", "noseg-sum-range"])
def test_team_return_equals_q_and_teams_add_up_to_f2(overrides):
    env = csc_env.parallel_env(SMALL, overrides=overrides)
    returns, infos = _random_episode(env, seed=11)
    m = env.sim.metrics(0)
    team = env.sim.layout.team_of_agent
    for i, a in enumerate(env.possible_agents):
        # cooperative reward: each agent's return over the mission is its team's q_Si (Table 1)
        assert returns[a] == pytest.approx(m.q[team[i]], rel=1e-9, abs=1e-12)
        assert infos[a]["q_team"] == pytest.approx(m.q[team[i]], rel=1e-12)
        assert infos[a]["f2"] == pytest.approx(m.f2, rel=1e-12)
        assert env.metrics["f2"] == pytest.approx(m.f2, rel=1e-12)
    first = [int(np.flatnonzero(team == t)[0]) for t in range(env.sim.n_teams)]
    f2 = sum(returns[env.possible_agents[i]] for i in first)
    assert f2 == pytest.approx(m.f2, rel=1e-9)
    assert 0.0 < m.f2 < 1.0  # something was learnt, not everything


def test_reward_is_the_weighted_sum_of_the_named_terms():
    w = {"env.reward.w_uncertainty": 2.0, "env.reward.w_detection": 0.5,
         "env.reward.w_outside": 0.25, "env.reward.team_credit": 0.5}
    env = csc_env.parallel_env(SMALL, overrides=w)
    rng = np.random.default_rng(3)
    env.reset(seed=2)
    saw_outside = saw_detection = False
    while env.agents:
        acts = {a: rng.uniform(-1, 1, size=1) for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        inside = env.sim.inside_own_area()[0]
        for i, a in enumerate(rew):
            assert {k for k in infos[a] if k.startswith("reward_")} == {
                "reward_uncertainty", "reward_detection", "reward_outside"}
            t = {k: infos[a]["reward_" + k] for k in ("uncertainty", "detection", "outside")}
            assert rew[a] == pytest.approx(2.0 * t["uncertainty"] + 0.5 * t["detection"]
                                           + 0.25 * t["outside"], rel=1e-12, abs=1e-15)
            assert t["outside"] == (0.0 if inside[i] else -1.0)
            saw_outside |= t["outside"] < 0
            saw_detection |= t["detection"] > 0
    assert saw_outside and saw_detection  # both terms were exercised


# --------------------------------------------------------------------------- seeding
def test_same_seed_gives_bit_identical_trajectories_maps_and_observations():
    e1 = csc_env.parallel_env(SMALL, fusion__comm_range_m=400.0)
    e2 = csc_env.parallel_env(SMALL, fusion__comm_range_m=400.0)
    o1, _ = e1.reset(seed=7)
    o2, _ = e2.reset(seed=7)
    rng = np.random.default_rng(0)
    while e1.agents:
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
        np.testing.assert_array_equal(e1.sim.pos, e2.sim.pos)
        np.testing.assert_array_equal(e1.sim.log_odds, e2.sim.log_odds)
        acts = {a: rng.uniform(-1, 1, size=1) for a in e1.agents}
        o1, r1, *_ = e1.step(acts)
        o2, r2, *_ = e2.step(dict(acts))
        assert r1 == r2
    np.testing.assert_array_equal(e1.state(), e2.state())


def test_reset_seed_streams_and_episodes():
    cfg = load_config(SMALL)
    env = csc_env.parallel_env(SMALL)
    env.reset()  # never seeded: stream cfg.world_seed, episode 0
    assert (env.world_seed, env.sensor_seed) == episode_seeds(cfg.world_seed, 0)
    env.reset()
    assert (env.world_seed, env.sensor_seed) == episode_seeds(cfg.world_seed, 1)
    obs_a, _ = env.reset(seed=5)
    prior_a = env.sim.log_odds0.copy()
    assert (env.world_seed, env.sensor_seed) == episode_seeds(5, 0)
    assert env.sim.world_seeds == [episode_seeds(5, 0)[0]]
    env.reset()
    assert (env.world_seed, env.sensor_seed) == episode_seeds(5, 1)
    assert not np.array_equal(env.sim.log_odds0, prior_a)  # a new world each episode
    obs_b, _ = env.reset(seed=5)  # back to the start of stream 5
    np.testing.assert_array_equal(env.sim.log_odds0, prior_a)
    for a in obs_a:
        np.testing.assert_array_equal(obs_a[a], obs_b[a])
    # stream worlds never collide with the explicit (held-out) seeds below 2**31
    assert env.world_seed >= 2**31


def test_options_fly_an_explicit_world_exactly_as_the_core_does():
    cfg = load_config(SMALL)
    env = csc_env.parallel_env(SMALL)
    env.reset(seed=1, options={"world_seed": 3, "sensor_seed": 7})
    assert env.sim.world_seeds == [3] and env.sim.sensor_seeds == [7]
    np.testing.assert_array_equal(env.sim.worlds[0].prior, make_world(cfg, 3).prior)
    ref = Simulation(cfg, batch=1)
    ref.reset(world_seeds=[3], sensor_seeds=[7])
    rng = np.random.default_rng(1)
    while env.agents:
        a = rng.uniform(-1.5, 1.5, size=ref.n_agents)
        env.step({ag: a[i:i + 1] for i, ag in enumerate(env.agents)})
        ref.step(a[None] * cfg.uav.turn_rate_max_rad_s)
        np.testing.assert_array_equal(env.sim.pos, ref.pos)
        np.testing.assert_array_equal(env.sim.log_odds, ref.log_odds)
    assert env.sim.metrics(0).f2 == ref.metrics(0).f2
    # one key alone keeps the stream's value of the other
    env.reset(seed=4, options={"world_seed": 9})
    assert env.world_seed == 9 and env.sensor_seed == episode_seeds(4, 0)[1]


# --------------------------------------------------------------------------- episodes
def test_truncation_flags_and_end_of_episode():
    env = csc_env.parallel_env(SMALL)
    n_steps = load_config(SMALL).mission.n_steps
    assert n_steps == 60
    obs, infos = env.reset(seed=0)
    assert set(infos) == set(env.possible_agents)
    assert [infos[a]["team"] for a in env.possible_agents] == [0, 0, 1, 1, 2, 2, 3, 3]
    for k in range(1, n_steps + 1):
        acts = {a: np.zeros(1, np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(acts)
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(acts)
        assert not any(term.values())
        last = k == n_steps
        assert all(v is last for v in trunc.values())
        assert all(infos[a]["TimeLimit.truncated"] is last for a in infos)
        assert (env.metrics is not None) is last
        assert env.agents == ([] if last else env.possible_agents)
    # the final observation still says 0 time left
    assert obs["uav_0"][-1] == 0.0
    assert env.step({}) == ({}, {}, {}, {}, {})
    with pytest.raises(ValueError, match="episode is over"):
        env.step({"uav_0": np.zeros(1)})
    m = env.metrics
    assert m["n_targets"] == 16 and len(m["first_detection_s"]) == 16
    assert all(v is None or 0 < v <= 60 for v in m["first_detection_s"])
    assert infos["uav_3"]["reflections"] == int(env.sim.reflections[0, 3])


def test_reflections_are_counted_per_agent():
    env = csc_env.parallel_env(SMALL)
    env.reset(seed=0)
    while env.agents:
        # hard left turn forever: circles of radius v / psi_dot = 83 m hit walls near the edges
        _, _, _, _, infos = env.step({a: np.ones(1) for a in env.agents})
    counts = [infos[a]["reflections"] for a in env.possible_agents]
    np.testing.assert_array_equal(counts, env.sim.reflections[0])
    assert sum(counts) > 0


def test_observations_of_one_step_are_not_overwritten_by_the_next():
    env = csc_env.parallel_env(SMALL)
    obs, _ = env.reset(seed=0)
    kept = {a: o.copy() for a, o in obs.items()}
    env.step({a: np.ones(1) for a in env.agents})
    for a in obs:
        np.testing.assert_array_equal(obs[a], kept[a])


def test_aec_and_parallel_give_the_same_rewards():
    par = csc_env.parallel_env(SMALL)
    aec = csc_env.env(SMALL)
    par.reset(seed=3)
    aec.reset(seed=3)
    rng = np.random.default_rng(5)
    for _ in range(5):
        acts = {a: rng.uniform(-1, 1, size=1).astype(np.float32) for a in par.agents}
        _, rew, *_ = par.step(acts)
        for a in aec.possible_agents:
            assert aec.agent_selection == a
            aec.step(acts[a])
        assert aec.rewards == rew


def test_max_cycles_and_gym_style_kwargs():
    env = csc_env.parallel_env(SMALL, max_cycles=5, fusion__mode="sum", env__obs_coarse=4)
    assert env.cfg.fusion.mode == "sum" and env.cfg.mission.n_steps == 5
    assert env.observation_space("uav_0").shape == (4 * 21 * 21 + 16 + 6,)
    env2 = csc_env.parallel_env(SMALL, overrides={"fusion.mode": "none"})
    assert env2.cfg.fusion.mode == "none"
    assert csc_env.parallel_env(load_config(SMALL)).cfg == load_config(SMALL)


# --------------------------------------------------------------------------- actions
def test_discrete_actions_are_evenly_spaced_turn_rates():
    # team 1 starts on the bottom edge heading 45 + psi0 = 90 deg (north): no wall in one step
    env = csc_env.parallel_env(SMALL, env__action_mode="discrete", env__n_discrete_actions=5,
                               mission__design__psi0_deg=45.0)
    env.reset(seed=0)
    h0 = env.sim.heading[0].copy()
    # 5 actions over [-0.3, 0.3] rad/s: -0.3, -0.15, 0, 0.15, 0.3; dt = 1 s
    acts = {a: np.int64(i % 5) for i, a in enumerate(env.agents)}
    env.step(acts)
    turned = (env.sim.heading[0, :2] - h0[:2])
    np.testing.assert_allclose(turned, [-0.3, -0.15], atol=1e-12)


def test_continuous_actions_scale_and_clip_eq10():
    env = csc_env.parallel_env(SMALL, mission__design__psi0_deg=45.0)
    env.reset(seed=0)
    h0 = env.sim.heading[0].copy()
    vals = [2.0, -0.5, 1.0, 0.0]  # agents 0, 1 of team 1 and ...
    acts = {a: np.array([vals[i % 4]], np.float32) for i, a in enumerate(env.agents)}
    env.step(acts)
    # 2.0 saturates at psi_dot_max = 0.3 rad/s (eq. 10); -0.5 -> -0.15 rad/s
    np.testing.assert_allclose(env.sim.heading[0, :2] - h0[:2], [0.3, -0.15], atol=1e-7)


# --------------------------------------------------------------------------- observations
def test_window_channels_by_hand():
    # One UAV per team; team 1 starts at the middle of S1's bottom edge: S1 is 13 cells wide,
    # so x = 6.5 * 50 = 325 m, y = 0, heading 45 + 45 = 90 deg (north). After one straight
    # step of v dt = 25 m it is at (325, 25): the centre of cell (iy, ix) = (0, 6).
    env = csc_env.parallel_env(SMALL, overrides={
        "mission.design.team_sizes": [1, 1, 1, 1], "mission.design.n_cx": 13,
        "mission.design.psi0_deg": 45.0})
    env.reset(seed=0)
    obs, *_ = env.step({a: np.zeros(1) for a in env.agents})
    sim = env.sim
    np.testing.assert_allclose(sim.pos[0, 0], [325.0, 25.0], atol=1e-9)
    K = 21
    flat = obs["uav_0"]
    win = flat[: 4 * K * K].reshape(4, K, K)
    # Heading up: window row r is (10 - r) cells ahead (north), column c is (c - 10) cells to
    # the right (east): cell (iy, ix) = (10 - r, 6 + c - 10). Rows r > 10 lie south of the
    # region (y < 0); columns c < 4 west of it (x < 0); columns c > 16 have ix >= 13, in S2.
    expect_mask = np.zeros((K, K))
    expect_mask[:11, 4:17] = 1.0
    np.testing.assert_array_equal(win[2], expect_mask)
    q = sim.agent_log_odds(0, 0)
    k_phi = env.cfg.uncertainty.k_phi
    phi = np.zeros((K, K))
    prob = np.zeros((K, K))
    for r in range(K):
        for c in range(K):
            iy, ix = 10 - r, 6 + c - 10
            if 0 <= iy < 40 and 0 <= ix < 40:
                phi[r, c] = math.exp(-k_phi * abs(q[iy, ix]))
                prob[r, c] = 1.0 / (1.0 + math.exp(q[iy, ix]))
    np.testing.assert_allclose(win[0], phi, rtol=1e-6)
    np.testing.assert_allclose(win[1], prob, rtol=1e-6)
    assert win[0][11:].max() == 0 and win[0][:, :4].max() == 0  # outside the region: 0
    assert win[3].max() == 0  # no teammates in a team of one
    # the cells under the footprint were looked at: their phi moved away from the prior's
    phi0 = np.exp(-k_phi * np.abs(sim.log_odds0[0]))
    assert not np.allclose(win[0][10, 9:12], phi0[0, 5:8])
    # own state: x/W, y/H, cos psi, sin psi, v/v_max, remaining time
    np.testing.assert_allclose(flat[-6:], [325 / 2000, 25 / 2000, 0.0, 1.0, 25 / 30, 59 / 60],
                               atol=1e-7)
    # coarse: mean phi over S1 (13 x 20 cells) in 8 x 8 blocks, block of cell = (i * 8) // n
    team_phi = sim.team_uncertainty()[0][:20, :13]
    acc = np.zeros((8, 8))
    cnt = np.zeros((8, 8))
    for iy in range(20):
        for ix in range(13):
            acc[(iy * 8) // 20, (ix * 8) // 13] += team_phi[iy, ix]
            cnt[(iy * 8) // 20, (ix * 8) // 13] += 1
    np.testing.assert_allclose(flat[4 * K * K: 4 * K * K + 64].reshape(8, 8), acc / cnt, rtol=1e-6)


def test_teammate_channel_by_hand():
    # Team 1 of two starts at x = 300 and 900 m on the bottom edge, heading north: each sees
    # the other 600 m = 12 cells to its side, at the window's centre row. With K = 31 (half 15):
    # uav_0 sees uav_1 at (row 15, col 15 + 12), uav_1 sees uav_0 at (15, 15 - 12).
    env = csc_env.parallel_env(SMALL, env__obs_window=31, mission__design__psi0_deg=45.0)
    obs, _ = env.reset(seed=0)
    K = 31
    for agent, col in (("uav_0", 27), ("uav_1", 3)):
        mates = obs[agent][3 * K * K: 4 * K * K].reshape(K, K)
        expect = np.zeros((K, K))
        expect[15, col] = 1.0
        np.testing.assert_array_equal(mates, expect)


def test_dict_observation_is_the_flat_one_split():
    flat_env = csc_env.parallel_env(SMALL)
    dict_env = csc_env.parallel_env(SMALL, env__obs_mode="dict")
    of, _ = flat_env.reset(seed=2)
    od, _ = dict_env.reset(seed=2)
    for _ in range(3):
        for a in of:
            K = 21
            np.testing.assert_array_equal(od[a]["window"].ravel(), of[a][: 4 * K * K])
            np.testing.assert_array_equal(od[a]["coarse"].ravel(), of[a][4 * K * K: 4 * K * K + 64])
            np.testing.assert_array_equal(od[a]["state"], of[a][-6:])
            assert dict_env.observation_space(a).contains(od[a])
        acts = {a: np.full(1, 0.3) for a in of}
        of, *_ = flat_env.step(acts)
        od, *_ = dict_env.step(acts)


def test_state_vector_by_hand():
    env = csc_env.parallel_env(SMALL)
    env.reset(seed=1)
    for _ in range(10):
        env.step({a: np.full(1, -0.4) for a in env.agents})
    s = env.state()
    sim = env.sim
    # 40 x 40 cells in 8 x 8 blocks of 5 x 5 cells
    blocks = sim.team_uncertainty()[0].reshape(8, 5, 8, 5).mean(axis=(1, 3))
    np.testing.assert_allclose(s[:64], blocks.ravel(), rtol=1e-6)
    pose = s[64:64 + 32].reshape(8, 4)
    np.testing.assert_allclose(pose[:, 0], sim.pos[0, :, 0] / 2000, rtol=1e-6)
    np.testing.assert_allclose(pose[:, 1], sim.pos[0, :, 1] / 2000, rtol=1e-6)
    np.testing.assert_allclose(pose[:, 2], np.cos(sim.heading[0]), atol=1e-7)
    np.testing.assert_allclose(pose[:, 3], np.sin(sim.heading[0]), atol=1e-7)
    assert s[-1] == pytest.approx(50 / 60)
    assert env.state_space.contains(s)


def test_boundary_none_observation_bounds_hold_off_the_region():
    # boundary "none": UAVs fly on past the wall; x/W leaves [0, 1] and must stay in the space
    env = csc_env.parallel_env(SMALL, uav__boundary="none")
    obs, _ = env.reset(seed=0)
    left = False
    while env.agents:
        obs, *_ = env.step({a: np.zeros(1) for a in env.agents})
        for a, o in obs.items():
            assert env.observation_space(a).contains(o)
        x = env.sim.pos[0]
        left |= bool(((x < 0) | (x > 2000)).any())
        assert env.state_space.contains(env.state())
    assert left


# --------------------------------------------------------------------------- render
def test_render_rgb_array_frame():
    env = csc_env.parallel_env(SMALL, render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(5):
        env.step({a: np.full(1, 0.5) for a in env.agents})
    f1 = env.render()
    assert f0.shape == f1.shape and f0.ndim == 3 and f0.shape[2] == 3 and f0.dtype == np.uint8
    assert f0.std() > 10  # not a blank image
    assert (f0 != f1).any()  # UAVs moved, maps changed
    env.close()


def test_render_human_without_display_warns_and_returns_none(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = csc_env.parallel_env(SMALL, render_mode="human")
    with pytest.warns(UserWarning, match="no display"):
        env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warns once only
        _, *_ = env.step({a: np.zeros(1) for a in env.agents})
        assert env.render() is None
    env.close()


def test_render_without_mode_warns():
    env = csc_env.parallel_env(SMALL)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.slow
def test_paper_scale_episode_returns_equal_q():
    env = csc_env.parallel_env(None)
    returns, infos = _random_episode(env, seed=0)
    m = env.sim.metrics(0)
    team = env.sim.layout.team_of_agent
    for i, a in enumerate(env.possible_agents):
        assert returns[a] == pytest.approx(m.q[team[i]], rel=1e-9)


# --------------------------------------------------------------------------- properties
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def _env_overrides(draw):
    ov = {
        "mission.segregated": draw(st.booleans()),
        "fusion.mode": draw(st.sampled_from(["consensus", "sum", "none"])),
        "fusion.comm_range_m": draw(st.one_of(st.none(), st.floats(100.0, 3000.0))),
        "uav.boundary": draw(st.sampled_from(["reflect", "none"])),
        "env.obs_mode": draw(st.sampled_from(["flat", "dict"])),
        "env.action_mode": draw(st.sampled_from(["continuous", "discrete"])),
        "env.obs_window": draw(st.sampled_from([3, 5, 11, 21, 31])),
        "env.obs_coarse": draw(st.integers(1, 12)),
        "env.n_discrete_actions": draw(st.sampled_from([3, 5, 9])),
        "mission.design.team_sizes": draw(st.lists(st.integers(1, 3), min_size=4, max_size=4)),
        "mission.design.psi0_deg": draw(st.floats(0.0, 90.0)),
        "mission.design.speed_m_s": draw(st.floats(15.0, 30.0)),
        "mission.design.n_cx": draw(st.integers(8, 32)),
        "mission.design.n_cy": draw(st.integers(8, 32)),
    }
    return ov, draw(st.integers(1, 25)), draw(st.integers(0, 2**32 - 1))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_env_overrides())
def test_property_random_configs_and_actions(case):
    ov, max_cycles, seed = case
    env = csc_env.parallel_env(SMALL, overrides=ov, max_cycles=max_cycles)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    discrete = ov["env.action_mode"] == "discrete"
    while env.agents:
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), a
        assert env.state_space.contains(env.state())
        if discrete:
            acts = {a: int(rng.integers(0, ov["env.n_discrete_actions"])) for a in env.agents}
        else:  # beyond [-1, 1] too: the turn rate saturates (eq. 10)
            acts = {a: rng.uniform(-3, 3, size=1) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(acts)
        for a, r in rew.items():
            assert np.isfinite(r)
            returns[a] += r
    for a, o in obs.items():
        assert env.observation_space(a).contains(o), a
    m = env.sim.metrics(0)
    team = env.sim.layout.team_of_agent
    for i, a in enumerate(env.possible_agents):
        assert returns[a] == pytest.approx(m.q[team[i]], rel=1e-9, abs=1e-12)
    if ov["uav.boundary"] == "reflect":
        x, y = env.sim.pos[0, :, 0], env.sim.pos[0, :, 1]
        assert ((x >= 0) & (x <= 2000) & (y >= 0) & (y <= 2000)).all()


def test_render_human_with_a_non_interactive_backend_falls_back(monkeypatch):
    import matplotlib

    monkeypatch.setenv("DISPLAY", ":99")  # claims a display, but the backend cannot show one
    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    env = csc_env.parallel_env(SMALL, render_mode="human")
    with pytest.warns(UserWarning, match="'agg' cannot open a window"):
        env.reset(seed=0)
    assert env.render() is None
    env.close()


def test_csc_env_env_is_the_aec_constructor_however_imported():
    import importlib

    from pettingzoo import AECEnv

    mod = importlib.import_module("csc_env.envs.csc_v0")  # importing the env module binds no `env` name
    assert isinstance(csc_env.env(SMALL), AECEnv)
    assert mod.env is csc_env.env


def test_state_blocks_when_the_grid_does_not_divide():
    # 40 cells in 7 blocks: cell i is in block (7 i) // 40, so blocks hold 6 or 5 cells
    env = csc_env.parallel_env(SMALL, env__obs_coarse=7)
    env.reset(seed=4)
    for _ in range(8):
        env.step({a: np.full(1, 0.7) for a in env.agents})
    phi = env.sim.team_uncertainty()[0]
    acc = np.zeros((7, 7))
    cnt = np.zeros((7, 7))
    for iy in range(40):
        for ix in range(40):
            acc[(7 * iy) // 40, (7 * ix) // 40] += phi[iy, ix]
            cnt[(7 * iy) // 40, (7 * ix) // 40] += 1
    assert set(cnt.ravel()) == {25.0, 30.0, 36.0}
    np.testing.assert_allclose(env.state()[:49], (acc / cnt).ravel(), rtol=1e-6)


def test_running_infos_are_the_returns_and_sightings_so_far():
    # with the default weights (1, 0, 0) and full team credit an agent's return so far is its
    # team's q_Si so far; f2 is the sum over teams; sightings count the core's first sightings
    env = csc_env.parallel_env(SMALL)
    _, infos = env.reset(seed=5)
    assert all(i["q_team"] == 0.0 and i["f2"] == 0.0 and i["detected_sighting"] == 0
               and i["reward_uncertainty"] == 0.0 and i["TimeLimit.truncated"] is True
               for i in infos.values())
    team = env.sim.layout.team_of_agent
    first = [env.possible_agents[int(np.flatnonzero(team == t)[0])] for t in range(env.sim.n_teams)]
    rng = np.random.default_rng(1)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        _, rew, _, _, infos = env.step({a: rng.uniform(-1, 1, size=1) for a in env.agents})
        for a in rew:
            returns[a] += rew[a]
            assert infos[a]["q_team"] == pytest.approx(returns[a], rel=1e-9, abs=1e-12)
            assert infos[a]["reward_uncertainty"] == rew[a]
        assert infos["uav_0"]["f2"] == pytest.approx(sum(returns[a] for a in first), rel=1e-9)
        assert infos["uav_5"]["detected_sighting"] == int((env.sim.first_sight[0] >= 0).sum())
    assert infos["uav_0"]["detected_sighting"] == env.metrics["detected_sighting"] > 0
