"""A checkpoint carries every observation normalisation constant it was trained with."""

from pathlib import Path

import numpy as np
import pytest

from csc_env.config import load_config
from csc_env.core import Simulation
from csc_env.envs.observation import observation_builder_for
from csc_env.policy import make_policy

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "configs" / "small.yaml")
CHECKPOINT = ROOT / "train" / "checkpoints" / "ppo_small.zip"


def _obs(cfg, pol):
    sim = Simulation(cfg)
    sim.reset(world_seeds=[3])
    return observation_builder_for(sim, pol.observation_settings(cfg)).build().copy()


def test_widening_the_bounds_does_not_change_what_a_loaded_policy_sees():
    cfg = load_config(SMALL)
    wide = load_config(SMALL, overrides={"bounds.speed_m_s": [15.0, 60.0]})
    pol = make_policy(f"ppo:{CHECKPOINT}", cfg)
    # the shipped checkpoint predates the record: it was trained on small.yaml's bound, 30 m/s
    assert pol.speed_max == 30.0
    a, b = _obs(cfg, pol), _obs(wide, make_policy(f"ppo:{CHECKPOINT}", wide))
    np.testing.assert_array_equal(a, b)
    # the state's v/v_max entry (index -2) is the speed over the trained bound: 25 / 30
    np.testing.assert_allclose(a[0, :, -2], 25.0 / 30.0, rtol=1e-6)
    # the config's own observations (the env's) do follow the config's bound
    sim = Simulation(wide)
    sim.reset(world_seeds=[3])
    np.testing.assert_allclose(observation_builder_for(sim).build()[0, :, -2], 25.0 / 60.0,
                               rtol=1e-6)


def test_a_recorded_constant_wins_over_the_legacy_value(tmp_path):
    from stable_baselines3 import PPO

    from csc_train.sb3.policy import SB3Policy, observation_record

    model = PPO.load(str(CHECKPOINT), device="cpu")
    wide = load_config(SMALL, overrides={"bounds.speed_m_s": [15.0, 50.0], "env.obs_window": 11})
    model.csc_observation, model.csc_normalisation = observation_record(wide)
    assert model.csc_normalisation == {"speed_max": 50.0}
    model.save(tmp_path / "m.zip")
    pol = SB3Policy.load(tmp_path / "m.zip", load_config(SMALL))
    assert pol.speed_max == 50.0
    np.testing.assert_allclose(_obs(load_config(SMALL), pol)[0, :, -2], 25.0 / 50.0, rtol=1e-6)
