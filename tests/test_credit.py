"""The difference reward (``env.reward.credit: difference``) against its plain twin and by hand.

``D_i`` is agent ``i``'s team's summed uncertainty had ``i``'s looks of the step been absent
minus the actual one, over ``Phi_O(0)``. The twin (``tests/reference.py``) re-runs the step's
sensing and fusion from the maps before it without the agent; the hand cases use closed forms.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import csc_env
import reference as ref
from csc_env.config import ConfigError, load_config
from csc_env.core import Simulation
from csc_env.envs.task import SearchTask

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
DIFF = {"env.reward.credit": "difference"}


def small(**overrides):
    return load_config(CONFIGS / "small.yaml", overrides={**DIFF, **overrides})


def _fly(cfg, steps, batch=2, seed=0, check=None):
    """Fly ``steps`` random steps; ``check(sim, prev_log_odds, terms)`` after each."""
    sim = Simulation(cfg, batch=batch)
    sim.reset(world_seeds=[3 + b for b in range(batch)], sensor_seeds=[11 + b for b in range(batch)])
    task = SearchTask(sim, cfg.env.reward)
    task.reset()
    rng = np.random.default_rng(seed)
    umax = cfg.uav.turn_rate_max_rad_s
    for _ in range(steps):
        prev = sim.log_odds.copy()
        sim.step(rng.uniform(-umax, umax, (batch, sim.n_agents)))
        _, terms = task.rewards()
        check(sim, prev, terms)
    return sim


def _footprints(sim, b):
    """Agent -> set of cells it observed in the step just taken (the reference footprint)."""
    g = sim.grid
    out = []
    for i in range(sim.n_agents):
        rect = sim.layout.rects[sim.layout.team_of_agent[i]]
        out.append(set(ref.footprint_cells(sim.pos[b, i, 0], sim.pos[b, i, 1],
                                           sim.footprint_radius, g.dx, g.dy, g.nx, g.ny, rect)))
    return out


# ----------------------------------------------------------------------------- the twin
@pytest.mark.parametrize("fusion", ["consensus", "sum", "none"])
@pytest.mark.parametrize("comm_range", [None, 400.0])
@pytest.mark.parametrize("segregated", [True, False])
@pytest.mark.parametrize("boundary", ["reflect", "none"])
def test_difference_reward_equals_its_twin(fusion, comm_range, segregated, boundary):
    """Fast kernel == re-fusing the step without the agent, every agent, copy and step; shared
    maps (unlimited range, consensus or sum) and per-agent maps (finite range, or none)."""
    over = {"fusion.mode": fusion, "mission.segregated": segregated, "uav.boundary": boundary,
            "mission.design.team_sizes": [3, 2, 4, 1]}
    if comm_range is not None:
        over["fusion.comm_range_m"] = comm_range
    seen = []

    def check(sim, prev, terms):
        want = ref.reference_difference_credit(sim, prev)
        np.testing.assert_allclose(terms["uncertainty"], want, rtol=1e-9, atol=1e-15)
        seen.append(np.abs(want).max())

    _fly(small(**over), steps=4, check=check)
    assert max(seen) > 1e-4  # the looks removed uncertainty: the comparison is not 0 == 0


def test_twin_where_footprints_overlap():
    """Teammates whose footprints overlap (R_s = 600 tan .4 = 254 m, teams of 4 about 300 m
    apart): the counterfactual keeps the teammates' looks of the shared cells."""
    overlaps = []

    def check(sim, prev, terms):
        np.testing.assert_allclose(terms["uncertainty"], ref.reference_difference_credit(sim, prev),
                                   rtol=1e-9, atol=1e-15)
        cells = _footprints(sim, 0)
        overlaps.append(any(cells[i] & cells[j] for i in range(sim.n_agents)
                            for j in range(i) if sim.layout.team_of_agent[i] == sim.layout.team_of_agent[j]))

    for fusion in ("consensus", "sum"):
        _fly(small(**{"uav.altitude_m": 600.0, "mission.design.team_sizes": [4, 4, 4, 4],
                      "fusion.mode": fusion}), steps=3, check=check)
    assert all(overlaps)


# ----------------------------------------------------------------------------- by hand
def _placed_sim(cfg, placements):
    """A one-copy sim where every agent not in ``placements`` sits in a sub-area not its own
    (it observes nothing); ``placements[i] = (x, y)`` is where agent ``i`` arrives after one
    step flying east."""
    sim = Simulation(cfg)
    sim.reset(world_seeds=[4], sensor_seeds=[9])
    v = sim.speed * sim.dt
    pos = np.array(sim.pos[0])
    for i in range(sim.n_agents):
        pos[i] = [1600.0, 500.0] if sim.layout.team_of_agent[i] == 0 else [300.0, 300.0]
    for i, (x, y) in placements.items():
        pos[i] = [x - v, y]
    sim.pos = pos[None].copy()
    sim.heading = np.zeros((1, sim.n_agents))
    return sim


@pytest.mark.parametrize("fusion", ["consensus", "sum", "none"])
def test_lone_looker_gets_its_teams_whole_drop(fusion):
    """Agent 0 is the only one of its team of 3 that looks: its reward is the team's whole drop
    this step (the counterfactual is the map before the step), its teammates get 0."""
    cfg = small(**{"fusion.mode": fusion, "mission.design.team_sizes": [3, 2, 2, 2]})
    sim = _placed_sim(cfg, {0: (512.0, 487.0)})
    task = SearchTask(sim, cfg.env.reward)
    task.reset()
    before = sim.team_phi_sum[0, 0]
    sim.step(np.zeros((1, sim.n_agents)))
    _, terms = task.rewards()
    assert sim.looks[0, 0] > 0 and sim.looks[0, 1:].sum() == 0
    drop = (before - sim.team_phi_sum[0, 0]) / sim.region_phi_sum0[0]
    assert drop != 0  # (here negative: misses push a likely cell through P = 0.5)
    assert terms["uncertainty"][0, 0] == pytest.approx(drop, rel=1e-9)
    np.testing.assert_array_equal(terms["uncertainty"][0, 1:], 0.0)


def test_disjoint_footprints_share_the_drop_exactly():
    """At the first step of small.yaml teammates are 600 m apart and R_s is 127 m: no cell is
    seen twice, so each agent's reward is the drop over its own footprint and a team's rewards
    add up to its drop (as under team credit one agent's does)."""
    cfg = small()
    sim = Simulation(cfg)
    sim.reset(world_seeds=[2], sensor_seeds=[5])
    task = SearchTask(sim, cfg.env.reward)
    task.reset()
    before = sim.team_phi_sum[0].copy()
    sim.step(np.zeros((1, sim.n_agents)))
    _, terms = task.rewards()
    cells = _footprints(sim, 0)
    assert sum(len(c) for c in cells) == len(set().union(*cells)) > 0
    team = sim.layout.team_of_agent
    drop = (before - sim.team_phi_sum[0]) / sim.region_phi_sum0[0]
    for t in range(sim.n_teams):
        assert terms["uncertainty"][0, team == t].sum() == pytest.approx(drop[t], rel=1e-9)


@pytest.mark.parametrize("fusion,a", [("consensus", 0.5), ("sum", 1.0), ("none", 0.5)])
def test_two_agents_seeing_the_same_cells(fusion, a):
    """Both agents of a team of 2 fly onto the same point; no targets and q = 1e-12, so every
    look is a miss, ``v = ln((1-q)/(1-p))``. Per footprint cell with prior ``Q0``, the team map
    becomes ``Q0 + 2 a v`` (``a = 1/2``: consensus, or none's mean of two maps; ``a = 1``: sum)
    and without either agent ``Q0 + a v``: each gets
    ``sum_c exp(-k|Q0 + a v|) - exp(-k|Q0 + 2 a v|)``, the same for both."""
    cfg = small(**{"fusion.mode": fusion, "prior.n_targets": 0, "sensor.p_false_alarm": 1e-12})
    sim = _placed_sim(cfg, {0: (512.0, 487.0), 1: (512.0, 487.0)})
    task = SearchTask(sim, cfg.env.reward)
    task.reset()
    q0 = sim.log_odds0[0].copy()
    before = sim.team_phi_sum[0, 0]
    sim.step(np.zeros((1, sim.n_agents)))
    _, terms = task.rewards()
    looks = ref.agent_looks(sim, 0, 0, sim.pos[0, 0])
    assert looks and not any(z for _, _, z, _ in looks)
    assert sim.looks[0, 0] == sim.looks[0, 1] == len(looks)
    k = sim.k_phi
    v = math.log((1 - 1e-12) / (1 - 0.9))
    want = sum(math.exp(-k * abs(q0[iy, ix] + a * v)) - math.exp(-k * abs(q0[iy, ix] + 2 * a * v))
               for iy, ix, _, _ in looks) / sim.region_phi_sum0[0]
    drop = sum(math.exp(-k * abs(q0[iy, ix])) - math.exp(-k * abs(q0[iy, ix] + 2 * a * v))
               for iy, ix, _, _ in looks) / sim.region_phi_sum0[0]
    assert terms["uncertainty"][0, 0] == pytest.approx(want, rel=1e-9)
    assert terms["uncertainty"][0, 1] == pytest.approx(want, rel=1e-9)
    assert (before - sim.team_phi_sum[0, 0]) / sim.region_phi_sum0[0] == pytest.approx(drop, rel=1e-9)
    np.testing.assert_array_equal(terms["uncertainty"][0, 2:], 0.0)


def test_look_weights_by_fusion_mode():
    """``a_i``: 1/n (consensus, none), n_i / n (sum with range: n_i neighbours with self)."""
    cfg = small(**{"fusion.comm_range_m": 400.0, "fusion.mode": "sum",
                   "mission.design.team_sizes": [3, 2, 2, 2]})
    sim = _placed_sim(cfg, {0: (300.0, 300.0), 1: (500.0, 300.0), 2: (1100.0, 300.0)})
    sim.step(np.zeros((1, sim.n_agents)))
    np.testing.assert_allclose(sim.look_weights()[0, :3], [2 / 3, 2 / 3, 1 / 3])
    for mode in ("consensus", "none"):
        cfg = small(**{"fusion.comm_range_m": 400.0, "fusion.mode": mode,
                       "mission.design.team_sizes": [3, 2, 2, 2]})
        sim = _placed_sim(cfg, {0: (300.0, 300.0), 1: (500.0, 300.0), 2: (1100.0, 300.0)})
        sim.step(np.zeros((1, sim.n_agents)))
        np.testing.assert_allclose(sim.look_weights()[0, :3], [1 / 3] * 3)


# ----------------------------------------------------------------------------- properties
def test_batch_invariance():
    """A copy's difference rewards do not depend on the copies stepped beside it (bit for bit)."""
    cfg = small(**{"mission.design.team_sizes": [3, 2, 4, 1]})
    worlds, sensors = [5, 6, 7], [1, 2, 3]
    rng = np.random.default_rng(4)
    u = rng.uniform(-0.3, 0.3, (6, 3, 10))

    def run(idx):
        sim = Simulation(cfg, batch=len(idx))
        sim.reset(world_seeds=[worlds[b] for b in idx], sensor_seeds=[sensors[b] for b in idx])
        task = SearchTask(sim, cfg.env.reward)
        task.reset()
        out = []
        for k in range(u.shape[0]):
            sim.step(u[k, idx])
            out.append(task.rewards()[1]["uncertainty"])
        return np.stack(out, axis=1)  # (B, steps, N)

    together = run([0, 1, 2])
    for b in range(3):
        np.testing.assert_array_equal(together[b], run([b])[0])


def test_team_credit_stays_the_default_and_bit_identical():
    """``credit: team`` (the default) pays every agent its team's drop, exactly as before."""
    base = load_config(CONFIGS / "small.yaml")
    assert base.env.reward.credit == "team"
    explicit = load_config(CONFIGS / "small.yaml", overrides={"env.reward.credit": "team"})
    sims = [Simulation(c) for c in (base, explicit)]
    tasks = [SearchTask(s, c.env.reward) for s, c in zip(sims, (base, explicit))]
    for s, t in zip(sims, tasks):
        s.reset(world_seeds=[1], sensor_seeds=[2])
        t.reset()
    team = sims[0].layout.team_of_agent
    rng = np.random.default_rng(0)
    for _ in range(5):
        u = rng.uniform(-0.3, 0.3, (1, sims[0].n_agents))
        prev = sims[0].team_phi_sum.copy()
        out = []
        for s, t in zip(sims, tasks):
            s.step(u)
            out.append(t.rewards()[0])
        np.testing.assert_array_equal(out[0], out[1])
        want = ((prev - sims[0].team_phi_sum) / sims[0].region_phi_sum0[:, None])[:, team]
        np.testing.assert_array_equal(out[0], want)


def test_difference_before_any_step_is_an_error():
    sim = Simulation(small())
    sim.reset()
    with pytest.raises(RuntimeError, match="no step"):
        sim.difference_credit()


@pytest.mark.parametrize("over,words", [
    ({"env.reward.credit": "diff"}, ["env.reward.credit", "team", "difference"]),
    ({"env.reward.credit": "difference", "env.reward.team_credit": 0.5},
     ["env.reward", "team_credit", "0.5", "credit: difference"]),
])
def test_bad_credit_config_names_the_field(over, words):
    with pytest.raises(ConfigError) as err:
        load_config(CONFIGS / "small.yaml", overrides=over)
    for w in words:
        assert w in str(err.value)


# ----------------------------------------------------------------------------- front ends
def test_env_and_vec_env_pay_the_difference_reward():
    """The PettingZoo env pays the twin's difference reward, and copy 0 of the batched SB3
    adapter seeded alike pays the env's (both build their rewards with SearchTask)."""
    from pettingzoo.test import parallel_api_test

    from csc_train.sb3.vec_env import CSCVecEnv

    over = {**DIFF, "mission.duration_s": 12.0}
    parallel_api_test(csc_env.parallel_env(CONFIGS / "small.yaml", overrides=over), num_cycles=20)
    env = csc_env.parallel_env(CONFIGS / "small.yaml", overrides=over)
    cfg = load_config(CONFIGS / "small.yaml", overrides=over)
    venv = CSCVecEnv(cfg, n_copies=2, seed=7)
    venv.reset()
    env.reset(seed=7)
    agents = env.possible_agents
    N = len(agents)
    rng = np.random.default_rng(1)
    for _ in range(env.sim.n_steps):
        act = rng.uniform(-1, 1, (venv.num_envs, 1)).astype(np.float32)
        prev = env.sim.log_odds.copy()
        _, rew, _, _, infos = env.step({a: act[i] for i, a in enumerate(agents)})
        want = ref.reference_difference_credit(env.sim, prev)[0]
        np.testing.assert_allclose([rew[a] for a in agents], want, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose([infos[a]["reward_uncertainty"] for a in agents], want,
                                   rtol=1e-9, atol=1e-15)
        _, vrew, _, _ = venv.step(act)
        np.testing.assert_allclose(vrew[:N], [rew[a] for a in agents], rtol=1e-6, atol=1e-12)
