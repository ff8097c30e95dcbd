"""PettingZoo's own API checkers over a matrix of env configurations (configs/small.yaml).

The matrix covers every value of each option at least once, and every pair of the main ones
(segregation x fusion x comm range) at least once: segregated and not, unlimited and finite
communication range, each fusion mode, flat and dict observations, continuous and discrete
actions.
"""

from __future__ import annotations

from pathlib import Path

import functools
import types
import warnings

import pytest
from gymnasium import spaces
from pettingzoo.test import (api_test, max_cycles_test, parallel_api_test, parallel_seed_test,
                             render_test, seed_test, state_test)

import csc_env

SMALL = str(Path(__file__).resolve().parents[1] / "configs" / "small.yaml")

MATRIX = {
    "seg-consensus-inf-flat-cont": {},
    "seg-sum-inf-dict-disc": {"fusion.mode": "sum", "env.obs_mode": "dict", "env.action_mode": "discrete"},
    "seg-none-flat-disc": {"fusion.mode": "none", "env.action_mode": "discrete"},
    "seg-consensus-range-dict": {"fusion.comm_range_m": 400.0, "env.obs_mode": "dict"},
    "seg-sum-range-flat": {"fusion.mode": "sum", "fusion.comm_range_m": 400.0},
    "noseg-consensus-inf-flat-disc": {"mission.segregated": False, "env.action_mode": "discrete"},
    "noseg-sum-range-dict-cont": {"mission.segregated": False, "fusion.mode": "sum",
                                  "fusion.comm_range_m": 400.0, "env.obs_mode": "dict"},
    "noseg-none-dict-disc": {"mission.segregated": False, "fusion.mode": "none",
                             "env.obs_mode": "dict", "env.action_mode": "discrete"},
    "noseg-consensus-range-flat-boundary-none": {"mission.segregated": False,
                                                 "fusion.comm_range_m": 400.0,
                                                 "uav.boundary": "none"},
}
IDS = list(MATRIX)


def _ctor(kind, overrides):
    fn = {"parallel": csc_env.parallel_env, "aec": csc_env.env}[kind]
    return functools.partial(fn, SMALL, overrides=overrides)


@pytest.fixture(autouse=True)
def _quiet_pettingzoo_advice():
    # the checkers warn about style (e.g. "Dict observation spaces probably should be Box");
    # those are advice, not failures. Failures are assertions.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


@pytest.mark.parametrize("name", IDS)
def test_parallel_api(name):
    parallel_api_test(_ctor("parallel", MATRIX[name])(), num_cycles=1000)


@pytest.mark.parametrize("name", IDS)
def test_parallel_seed(name):
    parallel_seed_test(_ctor("parallel", MATRIX[name]), num_cycles=500)


@pytest.mark.parametrize("name", IDS)
def test_aec_api(name):
    api_test(_ctor("aec", MATRIX[name])(), num_cycles=1000)


@pytest.mark.parametrize("name", IDS)
def test_aec_seed(name):
    seed_test(_ctor("aec", MATRIX[name]), num_cycles=500)


@pytest.mark.parametrize("name", IDS)
def test_state(name):
    ov = MATRIX[name]
    state_test(_ctor("aec", ov)(), _ctor("parallel", ov)(), num_cycles=10)


@pytest.mark.parametrize("name", ["seg-consensus-inf-flat-cont", "noseg-none-dict-disc"])
def test_max_cycles(name):
    ov = MATRIX[name]
    mod = types.SimpleNamespace(parallel_env=_ctor("parallel", ov), env=_ctor("aec", ov))
    max_cycles_test(mod)
    # and max_cycles really sets the episode length
    env = mod.parallel_env(max_cycles=7)
    env.reset(seed=0)
    n = 0
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
        n += 1
    assert n == 7


@pytest.mark.parametrize("name", ["seg-consensus-inf-flat-cont", "noseg-sum-range-dict-cont"])
def test_render(name, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    render_test(_ctor("aec", MATRIX[name]))


def test_spaces_are_the_same_objects_and_match_the_spec():
    env = csc_env.parallel_env(SMALL)
    a = env.possible_agents[0]
    assert env.possible_agents == [f"uav_{i}" for i in range(8)]
    assert env.action_space(a) is env.action_space(a)
    assert env.observation_space(a) is env.observation_space(a)
    act = env.action_space(a)
    assert isinstance(act, spaces.Box) and act.shape == (1,) and act.dtype.name == "float32"
    assert act.low[0] == -1.0 and act.high[0] == 1.0
    obs = env.observation_space(a)
    # 4 channels x 21 x 21 window + 8 x 8 coarse + 6 state values
    assert obs.shape == (4 * 21 * 21 + 64 + 6,) and obs.dtype.name == "float32"
    assert env.metadata["name"] == "csc_v0" and env.metadata["is_parallelizable"] is True
    assert env.metadata["render_modes"] == ["rgb_array", "human"]
    d = csc_env.parallel_env(SMALL, env__obs_mode="dict", env__action_mode="discrete",
                             env__n_discrete_actions=7)
    assert isinstance(d.action_space(a), spaces.Discrete) and d.action_space(a).n == 7
    o = d.observation_space(a)
    assert isinstance(o, spaces.Dict)
    assert o["window"].shape == (4, 21, 21) and o["coarse"].shape == (1, 8, 8)
    assert o["state"].shape == (6,)
    # the observation size does not depend on the grid: the paper's region gives the same size
    assert csc_env.parallel_env(None).observation_space(a).shape == obs.shape


def test_state_space_size():
    env = csc_env.parallel_env(SMALL)
    # 8 x 8 blocks of the region + (x, y, cos, sin) of 8 agents + remaining time
    assert env.state_space.shape == (64 + 4 * 8 + 1,)
    env.reset(seed=0)
    s = env.state()
    assert s.shape == env.state_space.shape and s.dtype.name == "float32"
    assert env.state_space.contains(s)


def test_supersuit_vec_env_path():
    # the SuperSuit route to SB3 (parameter sharing): every UAV one SB3 env; episodes end by
    # truncation at t_f with TimeLimit.truncated passed through for SB3's bootstrapping
    import numpy as np
    import supersuit as ss

    v = ss.pettingzoo_env_to_vec_env_v1(csc_env.parallel_env(SMALL, max_cycles=5))
    v = ss.concat_vec_envs_v1(v, 2, num_cpus=0, base_class="stable_baselines3")
    obs = v.reset()
    assert obs.shape == (16, 4 * 21 * 21 + 64 + 6) and v.num_envs == 16
    for k in range(5):
        obs, rew, done, info = v.step(np.zeros((16, 1), np.float32))
        assert done.all() == (k == 4) and not (done.any() and k < 4)
        assert np.isfinite(rew).all()
    assert all(i["TimeLimit.truncated"] for i in info) and "terminal_observation" in info[0]
    v.close()


@pytest.mark.parametrize("name", IDS)
def test_infos_have_the_same_numeric_keys_at_reset_and_every_step(name):
    # the contract TorchRL's PettingZooWrapper, BenchMARL and RLlib read: a key seen only at
    # step, or a non-numeric value, breaks them
    import numbers

    from csc_env.envs.csc_v0 import INFO_KEYS

    env = _ctor("parallel", MATRIX[name])()
    _, infos = env.reset(seed=0)
    seen = [infos]
    while env.agents:
        *_, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        seen.append(infos)
    assert len(seen) == env.max_cycles + 1
    for infos in seen:
        assert set(infos) == set(env.possible_agents)
        for a, info in infos.items():
            assert tuple(info) == INFO_KEYS
            assert all(isinstance(v, numbers.Real) for v in info.values()), (a, info)
