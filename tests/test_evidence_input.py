"""The optional observation part ``env.obs_evidence`` (the team's summed look log-likelihood
ratios, heading-up): values worked out by hand, a plain twin of its window on flown missions
(shared and per-agent maps), the env's spaces, widening a trained network to it, and expert
iteration with ``add_inputs`` (``configs/bc_exit_paper_evidence.yaml``)."""

import math

import numpy as np
import pytest
from stable_baselines3 import PPO

from csc_env.config import ConfigError, load_config
from csc_env.config.limits import env_observation_size
from csc_env.core import Simulation
from csc_env.core.models import look_increments
from csc_env.envs.observation import ObservationBuilder
from csc_env.experiment.missions import run_missions
from csc_train.sb3.policy import SB3Policy
from csc_train.sb3.widen import widen_observation, widened_space
from csc_train.shipped import shipped_checkpoint
from test_team_inputs import fly_checking_the_space

K = 21
BASE = 4 * K * K + 8 * 8 + 6  # 1834: window, coarse, state
SIZES = [3, 1, 2, 2]  # team 0 of three UAVs: a look moves its map by a third under consensus


def _sim(batch=1, **over):
    cfg = load_config("small", overrides={"env.obs_evidence": True,
                                          "mission.design.team_sizes": SIZES, **over})
    sim = Simulation(cfg, batch=batch)
    sim.reset(world_seeds=list(range(5, 5 + batch)))
    return cfg, sim, ObservationBuilder(sim, cfg.env, speed_max=30.0)


def _evidence(o, agent):
    return o[agent, BASE:].reshape(K, K)


def test_the_size_adds_one_window():
    cfg = load_config("small")
    assert env_observation_size(cfg.env.model_copy(update={"obs_evidence": True})) == BASE + K * K
    assert env_observation_size(cfg.env.model_copy(update={"obs_evidence": True,
                                                          "obs_teammates": 2})) \
        == BASE + 12 + K * K


def test_evidence_by_hand():
    cfg, sim, b = _sim()
    miss = math.log(0.9 / 0.1)  # ln((1 - q) / (1 - p)), p = 0.9, q = 0.1 (the small config)
    assert (cfg.sensor.p_detect, cfg.sensor.p_false_alarm) == (0.9, 0.1)
    assert sim.inc_miss == pytest.approx(miss)
    # agent 0 (team 0: cells ix < 24, iy < 20) at (500, 500) m facing east
    assert list(sim.layout.rects[0]) == [0, 24, 0, 20]
    sim.pos[0, 0] = (525.0, 525.0)   # cell (10, 10)
    sim.heading[0, 0] = 0.0
    q0 = sim.log_odds0[0]
    # two misses' worth, three cells ahead: its team's map holds a third of each (consensus)
    sim.log_odds[0, 0, 10, 13] = q0[10, 13] + 2 * miss / 3
    # one hit two cells to the right (south, facing east): -1 miss's worth
    sim.log_odds[0, 0, 8, 10] = q0[8, 10] - miss / 3
    # team 1's cell (ix = 24) seen from agent 0's window: not its own sub-area, 0 whatever it holds
    sim.log_odds[0, 0, 10, 24] = q0[10, 24] + 5 * miss
    ev = _evidence(b.build()[0], 0)
    assert ev[10 - 3, 10] == pytest.approx(math.tanh(2 / 4), abs=1e-6)   # row 0 is ahead
    assert ev[10, 10 + 2] == pytest.approx(math.tanh(-1 / 4), abs=1e-6)  # right of the UAV
    assert ev[10, 10] == 0.0 and ev[10 - 14, 10] == 0.0
    assert np.count_nonzero(ev) == 2
    # agent 3 (team 1, alone: scale 1) sees its own cell at the full five misses
    sim.pos[0, 3] = (1225.0, 525.0)  # cell (24, 10)
    sim.heading[0, 3] = math.pi / 2  # north: the cell is the centre
    assert _evidence(b.build()[0], 3)[10, 10] == pytest.approx(math.tanh(5 / 4), abs=1e-6)
    # outside the region: a UAV at the west wall facing west sees 0 ahead
    sim.pos[0, 1] = (10.0, 525.0)
    sim.heading[0, 1] = math.pi
    sim.log_odds[0, 0] = q0 + miss  # every cell looked at once... by the map's accounting
    ev1 = _evidence(b.build()[0], 1)
    assert np.all(ev1[:10, 10] == 0.0)                      # ahead: beyond the wall
    assert ev1[10, 10] == pytest.approx(math.tanh(3 / 4), abs=1e-6)


def _twin(sim):
    """Every UAV's evidence window by plain loops over the window's cells (docs/env.md)."""
    cfg, g, lay = sim.cfg, sim.grid, sim.layout
    p, q = cfg.sensor.p_detect, cfg.sensor.p_false_alarm
    miss = look_increments(p, q)[1]
    consensus = cfg.fusion.mode == "consensus"
    out = np.zeros((sim.batch, sim.n_agents, K, K))
    half = K // 2
    for b in range(sim.batch):
        for i in range(sim.n_agents):
            t = lay.team_of_agent[i]
            n = lay.team_sizes[t] if consensus else 1
            x0, x1, y0, y1 = lay.rects[t]
            m = 0 if sim.shared else i
            x, y = sim.pos[b, i]
            c, s = math.cos(sim.heading[b, i]), math.sin(sim.heading[b, i])
            for r in range(K):
                for col in range(K):
                    ahead, right = (half - r) * g.dx, (col - half) * g.dx
                    px, py = x + ahead * c + right * s, y + ahead * s - right * c
                    ix, iy = math.floor(px / g.dx), math.floor(py / g.dy)
                    if x0 <= ix < x1 and y0 <= iy < y1:
                        e = (sim.log_odds[b, m, iy, ix] - sim.log_odds0[b, iy, ix]) * n / miss
                        out[b, i, r, col] = math.tanh(e / 4)
    return out


@pytest.mark.parametrize("over", [{}, {"fusion.comm_range_m": 400.0}, {"fusion.mode": "sum"},
                                  {"fusion.mode": "none"}],
                         ids=["shared-consensus", "range-consensus", "shared-sum", "none"])
def test_evidence_equals_its_twin_on_flown_missions(over):
    _, sim, b = _sim(batch=2, **over)
    rng = np.random.default_rng(4)
    assert sim.shared == (not over or over == {"fusion.mode": "sum"})
    seen = 0
    for _ in range(12):
        sim.step(rng.uniform(-0.3, 0.3, (2, sim.n_agents)))
        o = b.build()
        ev = o[..., BASE:].reshape(2, sim.n_agents, K, K)
        np.testing.assert_allclose(ev, _twin(sim), atol=2e-6)
        seen = max(seen, np.count_nonzero(ev))
    assert seen > 50  # the looks do show


def test_under_consensus_one_look_reads_as_one_miss():
    """A first step's looks under consensus with every member in range: a cell one UAV saw and
    none of its teammates did, with no target, reads +1 miss (tanh 1/4) or, for a false alarm,
    -1 (tanh -1/4), whatever the team's size: the team's map moved by 1/N of it."""
    _, sim, b = _sim()
    sim.step(np.zeros((1, sim.n_agents)))
    o = b.build()[0]
    vals = np.unique(o[:, BASE:].astype(np.float64))
    looks = np.tanh(np.arange(-3, 4) / 4)  # a cell seen by up to three UAVs of a team
    assert np.all(np.min(np.abs(vals[:, None] - looks[None, :]), axis=1) < 1e-6)
    assert np.any(np.abs(vals - math.tanh(1 / 4)) < 1e-6)


def test_the_parts_every_policy_sees_do_not_move():
    _, sim, wide = _sim()
    plain = ObservationBuilder(sim, sim.cfg.env.model_copy(update={"obs_evidence": False}),
                               speed_max=30.0)
    for _ in range(3):
        np.testing.assert_array_equal(wide.build()[..., :BASE], plain.build())
        sim.step(np.full((1, sim.n_agents), 0.2))


@pytest.mark.parametrize("mode", ["flat", "dict"])
def test_the_env_space_holds_it(mode):
    obs, space = fly_checking_the_space({"env.obs_evidence": True, "env.obs_teammates": 1,
                                         "env.obs_mode": mode}, 6)
    if mode == "dict":
        assert obs["uav_0"]["evidence"].shape == (1, K, K)
        assert np.count_nonzero(obs["uav_0"]["evidence"]) > 0
    else:
        assert space.shape == (BASE + 6 + K * K,)


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="obs_evidence"):
        load_config("small", overrides={"env.obs_evidence": 1})


def test_a_network_widened_to_it_flies_as_before_and_the_order_is_kept(tmp_path):
    cfg = load_config("small", overrides={"mission.duration_s": 20.0})
    model = PPO.load(str(shipped_checkpoint("learned_small")), device="cpu")
    add = {"obs_evidence": True}
    assert widen_observation(model, add, widened_space(cfg, model, add))
    assert model.csc_observation == {"obs_window": 21, "obs_coarse": 8, "obs_evidence": True}
    model.save(tmp_path / "ev.zip")
    old = SB3Policy.load(shipped_checkpoint("learned_small"), cfg)
    new = SB3Policy.load(tmp_path / "ev.zip", cfg)
    assert new.obs_size == old.obs_size + K * K
    a = run_missions(cfg, old, world_seeds=[10000, 10001], record_paths=False)
    b = run_missions(cfg, new, world_seeds=[10000, 10001], record_paths=False)
    assert [m.f2 for m in a.metrics] == [m.f2 for m in b.metrics]
    # teammates come before evidence: their inputs cannot be appended after it
    with pytest.raises(ConfigError, match="obs_teammates comes before obs_evidence"):
        widen_observation(model, {"obs_teammates": 1}, None)


def test_expert_iteration_with_add_inputs_starts_as_its_init_flies(tmp_path):
    """bc add_inputs: the init widened with zero weights flies round 0 exactly as the init does;
    the result reads the evidence. Config errors name the field."""
    from csc_train.bc.config import load_bc_config
    from csc_train.bc.imitation import BCArgs, train_bc

    base = dict(config="configs/ppo_small.yaml", teacher="planner-seeded:student",
                init=str(shipped_checkpoint("learned_small")), episodes=2, copies=2,
                dagger_rounds=0, epochs=1, learning_rate=3e-4, progress=False,
                env_overrides={"env.action_mode": "discrete", "env.n_discrete_actions": 5,
                               "env.obs_window": 21, "mission.duration_s": 10.0})
    plain = BCArgs(out=str(tmp_path / "plain.zip"), **base)
    wide = BCArgs(out=str(tmp_path / "ev.zip"), add_inputs={"obs_evidence": True}, **base)
    train_bc(plain)
    model = train_bc(wide)
    assert wide.log[0]["f2_flown_mean"] == plain.log[0]["f2_flown_mean"]
    assert model.observation_space.shape == (BASE + K * K,)
    assert PPO.load(tmp_path / "ev.zip", device="cpu").csc_observation["obs_evidence"] is True
    bc = load_bc_config("configs/bc_exit_paper_evidence.yaml")
    assert bc.add_inputs == {"obs_evidence": True}
    assert bc.model_copy(update={"add_inputs": {}}) == load_bc_config("configs/bc_exit_paper.yaml")
    with pytest.raises(ConfigError, match="add_inputs widens the checkpoint .* needs init"):
        load_bc_config("configs/bc_small.yaml", overrides={"add_inputs": {"obs_evidence": True}})
    with pytest.raises(ConfigError, match="obs_evidenc'"):
        load_bc_config("configs/bc_exit_paper.yaml", overrides={"add_inputs": {"obs_evidenc": 1}})
    with pytest.raises(ConfigError, match="needs bc.init"):
        train_bc(BCArgs(add_inputs={"obs_evidence": True}, out=str(tmp_path / "x.zip"),
                        progress=False))
