"""The optional observation parts (``env.obs_last_turn``, ``env.obs_teammates``) against values
worked out by hand, the env's spaces, and widening a trained network to them
(``train/sb3/widen.py``, ES ``add_inputs``) without changing what it flies."""

import math

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from csc_env.config import ConfigError, load_config
from csc_env.config.limits import env_observation_size
from csc_env.core import Simulation
from csc_env.envs.csc_v0 import CSCParallelEnv
from csc_env.envs.observation import ObservationBuilder
from csc_env.experiment.missions import run_missions
from csc_train.sb3.policy import SB3Policy
from csc_train.sb3.widen import widen_observation, widened_space
from csc_train.shipped import shipped_checkpoint

BASE = 4 * 21 * 21 + 8 * 8 + 6  # 1834: window, coarse, state


def _sim(**env):
    cfg = load_config("small", overrides={f"env.{k}": v for k, v in env.items()}
                      | {"mission.design.team_sizes": [3, 1, 2, 2]})
    sim = Simulation(cfg, batch=1)
    sim.reset(world_seeds=[5])
    return cfg, sim, ObservationBuilder(sim, cfg.env, speed_max=30.0)


def test_the_sizes_add_one_and_six_per_teammate():
    cfg = load_config("small")
    assert env_observation_size(cfg.env) == BASE
    assert env_observation_size(cfg.env.model_copy(update={"obs_last_turn": True})) == BASE + 1
    assert env_observation_size(cfg.env.model_copy(update={"obs_last_turn": True,
                                                          "obs_teammates": 4})) == BASE + 25
    assert env_observation_size({"obs_window": 11, "obs_coarse": 4, "obs_last_turn": False,
                                 "obs_teammates": 2}) == 4 * 121 + 16 + 6 + 12


def test_teammate_features_by_hand():
    _, sim, b = _sim(obs_last_turn=True, obs_teammates=3)
    # team 0 is agents 0, 1, 2 (team sizes 3, 1, 2, 2); agent 3 is alone in team 1
    assert list(sim.layout.team_members[0, :3]) == [0, 1, 2]
    sim.pos[0, 0] = (500.0, 500.0)
    sim.heading[0, 0] = 0.0                     # east
    sim.pos[0, 1] = (600.0, 550.0)              # 100 m east, 50 m north of agent 0
    sim.heading[0, 1] = math.pi / 2             # north
    sim.pos[0, 2] = (500.0, 250.0)              # 250 m south of agent 0
    sim.heading[0, 2] = math.pi
    sim.turn_rate[0, :3] = (0.3, -0.15, 0.06)   # rad/s; psi_dot_max = 0.3
    o = b.build()[0]
    unit = 10 * 50.0                            # half a 21-cell window: 10 cells of 50 m
    assert o[0, BASE] == pytest.approx(1.0)     # own last turn: 0.3 / 0.3
    mates = o[0, BASE + 1:].reshape(3, 6)
    # nearest first: agent 1 (112 m) then agent 2 (250 m), then an empty slot
    np.testing.assert_allclose(mates[0], [1, 100 / unit, -50 / unit, 0, 1, -0.5], atol=1e-6)
    # agent 2 is 250 m to the right of an east-facing UAV; it flies west: dpsi = pi
    np.testing.assert_allclose(mates[1], [1, 0, 250 / unit, -1, 0, 0.2], atol=1e-6)
    np.testing.assert_array_equal(mates[2], np.zeros(6))
    # agent 1 faces north: agent 0 is 50 m behind and 100 m to its left; dpsi = -pi/2
    m1 = o[1, BASE + 1:].reshape(3, 6)
    np.testing.assert_allclose(m1[0], [1, -50 / unit, -100 / unit, 0, -1, 1.0], atol=1e-6)
    assert o[1, BASE] == pytest.approx(-0.5)
    # agent 3 has no teammate: every slot empty
    np.testing.assert_array_equal(o[3, BASE + 1:], np.zeros(18))


def test_equal_distances_go_to_the_lower_index():
    _, sim, b = _sim(obs_teammates=1)
    sim.pos[0, 0] = (500.0, 500.0)
    sim.pos[0, 1] = (500.0, 600.0)
    sim.pos[0, 2] = (500.0, 400.0)
    sim.heading[0, :3] = (math.pi / 2, 0.0, 1.0)
    o = b.build()[0]
    # agent 0 faces north: agent 1 (the lower index) is 100 m ahead, agent 2 as far behind
    np.testing.assert_allclose(o[0, BASE:BASE + 3], [1, 100 / 500, 0], atol=1e-6)


def test_the_last_turn_is_the_rate_as_flown_and_zero_before_the_first_step():
    _, sim, b = _sim(obs_last_turn=True)
    np.testing.assert_array_equal(b.build()[0, :, BASE], np.zeros(sim.n_agents))
    u = np.array([[0.5, -0.15, 0.0, -2.0, 0.03, 0.3, -0.3, 0.1]])
    sim.step(u)  # clipped to +-0.3 (eq. 10)
    np.testing.assert_allclose(b.build()[0, :, BASE],
                               [1.0, -0.5, 0.0, -1.0, 0.1, 1.0, -1.0, 1 / 3], atol=1e-6)


def test_the_parts_every_policy_sees_do_not_move():
    _, sim, plain = _sim()
    cfg = sim.cfg
    wide = ObservationBuilder(sim, cfg.env.model_copy(update={"obs_last_turn": True,
                                                             "obs_teammates": 2}), speed_max=30.0)
    for _ in range(3):
        a, w = plain.build(), wide.build()
        assert w.shape[-1] == BASE + 13
        np.testing.assert_array_equal(w[..., :BASE], a)
        sim.step(np.full((1, sim.n_agents), 0.2))


def fly_checking_the_space(overrides: dict, steps: int):
    """Fly a small mission with random turns for ``steps`` steps, asserting that every agent's
    observation before each step lies in the env's space; the last observations and the space."""
    env = CSCParallelEnv("small", overrides=overrides)
    obs, _ = env.reset(seed=2)
    space = env.observation_space("uav_0")
    rng = np.random.default_rng(0)
    for _ in range(steps):
        for a in env.agents:
            assert space.contains(obs[a]), a
        obs, *_ = env.step({a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents})
    return obs, space


@pytest.mark.parametrize("mode", ["flat", "dict"])
def test_the_env_spaces_hold_the_new_parts(mode):
    obs, space = fly_checking_the_space({"env.obs_last_turn": True, "env.obs_teammates": 2,
                                         "env.obs_mode": mode}, 5)
    if mode == "dict":
        assert obs["uav_0"]["last_turn"].shape == (1,)
        assert obs["uav_0"]["teammates"].shape == (2, 6)
        # teams of 2: the second slot is empty
        np.testing.assert_array_equal(obs["uav_0"]["teammates"][1], np.zeros(6))
    else:
        assert space.shape == (BASE + 13,)


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="obs_teammates"):
        load_config("small", overrides={"env.obs_teammates": -1})
    with pytest.raises(ConfigError, match="obs_last_turn"):
        load_config("small", overrides={"env.obs_last_turn": "sometimes"})


ADD = {"obs_last_turn": True, "obs_teammates": 1}


def _widened(cfg):
    model = PPO.load(str(shipped_checkpoint("learned_small")), device="cpu")
    assert widen_observation(model, ADD, widened_space(cfg, model, ADD))
    return model


def test_a_widened_network_flies_exactly_as_before(tmp_path):
    cfg = load_config("small", overrides={"mission.duration_s": 20.0})
    model = _widened(cfg)
    assert model.csc_observation == {"obs_window": 21, "obs_coarse": 8, **ADD}
    model.save(tmp_path / "wide.zip")
    old = SB3Policy.load(shipped_checkpoint("learned_small"), cfg)
    new = SB3Policy.load(tmp_path / "wide.zip", cfg)
    assert new.obs_size == old.obs_size + 7
    a = run_missions(cfg, old, world_seeds=[10000, 10001], record_paths=False)
    b = run_missions(cfg, new, world_seeds=[10000, 10001], record_paths=False)
    assert [m.f2 for m in a.metrics] == [m.f2 for m in b.metrics]
    # and the new inputs do reach the actions once their weights move
    first = next(m for m in new.policy.modules() if isinstance(m, torch.nn.Linear))
    assert first.in_features == old.obs_size + 7
    with torch.no_grad():
        first.weight[:, -7:] = 5.0
    c = run_missions(cfg, new, world_seeds=[10000, 10001], record_paths=False)
    assert [m.f2 for m in c.metrics] != [m.f2 for m in a.metrics]


def test_an_old_record_flies_without_the_new_parts_whatever_the_config_says():
    cfg = load_config("small", overrides={"env.obs_last_turn": True, "env.obs_teammates": 3})
    pol = SB3Policy.load(shipped_checkpoint("learned_small"), cfg)
    assert pol.observation_settings(cfg).env.obs_teammates == 0
    assert not pol.observation_settings(cfg).env.obs_last_turn


def test_widening_refuses_what_it_cannot_do():
    cfg = load_config("small")
    model = _widened(cfg)
    with pytest.raises(ConfigError, match="would remove inputs"):
        widen_observation(model, {"obs_teammates": 0}, None)
    with pytest.raises(ConfigError, match="not an observation part"):
        widen_observation(model, {"obs_window": 31}, None)
    assert not widen_observation(model, ADD, None)  # already there: nothing to do


def test_es_add_inputs_is_validated_and_starts_from_the_checkpoint(tmp_path):
    from csc_train.es.config import load_es_config
    from csc_train.es.search import train_es_run

    base = {"algo": "es", "init": "learned_small", "env_config": "small",
            "env_overrides": {"mission.duration_s": 10.0}, "iterations": 2, "pairs": 1,
            "worlds": 1, "eval": {"worlds": 2, "every": 2}}
    for bad, word in [({"obs_teammate": 1}, "obs_teammate"),
                      ({"obs_teammates": 1.5}, "obs_teammates"),
                      ({"obs_last_turn": 1}, "obs_last_turn")]:
        with pytest.raises(ConfigError, match=word):
            load_es_config({**base, "add_inputs": bad})
    once = {**base, "iterations": 1, "eval": {"worlds": 2, "every": 1}}
    plain = train_es_run(load_es_config(once), tmp_path / "plain", log=lambda s: None)
    wide = train_es_run(load_es_config({**base, "add_inputs": ADD}), tmp_path / "wide",
                        log=lambda s: None)
    assert plain.observation_space.shape == (BASE,) and wide.observation_space.shape == (BASE + 7,)
    rows = {n: (tmp_path / n / "evaluations.csv").read_text().splitlines()[1].split(",")
            for n in ("plain", "wide")}
    assert rows["wide"][5] == rows["plain"][5]  # iteration 0: the checkpoint's own f2
    assert PPO.load(tmp_path / "wide" / "final.zip", device="cpu").csc_observation \
        == {"obs_window": 21, "obs_coarse": 8, **ADD}
