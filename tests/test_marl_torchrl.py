"""TorchRL: the generic PettingZooWrapper over the env matrix, and the batched env against it."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("torchrl", reason="needs the [marl] extra")

import torch  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import csc_env  # noqa: E402
from csc_env.core import episode_seeds  # noqa: E402
from csc_env.envs.csc_v0 import INFO_KEYS  # noqa: E402
from test_env_api import IDS, MATRIX, SMALL  # noqa: E402
from csc_train.marl.torchrl_env import CSCTorchRLEnv  # noqa: E402


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "tested with pettingzoo 1.24.3"
        yield


def _wrapper(overrides, **kw):
    return PettingZooWrapper(env=csc_env.parallel_env(SMALL, overrides=overrides, **kw),
                             return_state=True)


@pytest.mark.parametrize("name", IDS)
def test_pettingzoo_wrapper_passes_check_env_specs_and_rolls_out(name):
    w = _wrapper(MATRIX[name], max_cycles=12)
    check_env_specs(w, seed=0)
    td = w.rollout(30, break_when_any_done=False)  # past the end: auto-resets after step 12
    assert td.batch_size == (30,)
    done = td["next", "done"].squeeze(-1)
    np.testing.assert_array_equal(done.nonzero().ravel().numpy(), [11, 23])
    assert set(td["next", "uav", "info"].keys()) == set(INFO_KEYS)
    # the info TensorDict carries the env's numbers: the final f2 is the mission's
    f2 = td["next", "uav", "info", "f2"][11]
    assert (f2 == f2[0]).all() and 0 < float(f2[0]) < 1
    n = len(w.group_map["uav"])
    assert td["next", "state"].shape == (30, w.observation_spec["state"].shape[-1])
    assert td["uav", "observation"].shape[:2] == (30, n)


def _drive_wrapper(w, world, sensor, actions):
    """Reset the wrapper onto (world, sensor) and step it with ``actions[k]`` (N, ...)."""
    tds = [w.reset(options={"world_seed": world, "sensor_seed": sensor})]
    td = tds[0]
    for a in actions:
        td = td.clone()
        td["uav", "action"] = a
        out = w.step(td)
        tds.append(out["next"])
        td = out["next"]
    return tds


@pytest.mark.parametrize("overrides", [
    {},
    {"env.action_mode": "discrete", "mission.segregated": False, "fusion.comm_range_m": 400.0},
], ids=["continuous", "discrete-noseg-range"])
def test_batched_env_equals_the_wrapper_on_the_same_seeds(overrides):
    B, T = 2, 12
    env = CSCTorchRLEnv(SMALL, n_copies=B, seed=5, overrides=overrides | {"mission.duration_s": 12.0})
    w = _wrapper(overrides, max_cycles=T)
    rng = np.random.default_rng(0)
    for episode in range(2):  # the second reset moves every copy to the stream's next episode
        first = env.reset()
        acts = []
        td = first
        nexts = []
        for k in range(T):
            if overrides.get("env.action_mode") == "discrete":
                a = torch.as_tensor(rng.integers(0, 5, size=(B, env.n_agents)))
            else:
                a = torch.as_tensor(rng.uniform(-1.3, 1.3, size=(B, env.n_agents, 1)),
                                    dtype=torch.float32)
            acts.append(a)
            td = td.clone()
            td["uav", "action"] = a
            out = env.step(td)
            nexts.append(out["next"])
            td = out["next"]
        for c in range(B):
            world, sensor = episode_seeds(5, episode, copy=c)
            ref = _drive_wrapper(w, world, sensor, [a[c] for a in acts])
            mine = [first] + nexts
            for k, (r, m) in enumerate(zip(ref, mine)):
                m = m[c]
                for key in [("uav", "observation"), "state", "done", "truncated", "terminated",
                            ("uav", "done"), ("uav", "truncated")] + \
                           [("uav", "info", i) for i in INFO_KEYS] + \
                           ([("uav", "reward")] if k else []):
                    torch.testing.assert_close(m[key], r[key], rtol=0, atol=0,
                                               msg=lambda s: f"copy {c} step {k} {key}: {s}")
        assert bool(nexts[-1]["done"].all()) and not bool(nexts[-2]["done"].any())


def test_batched_env_passes_check_env_specs_and_auto_resets_in_rollout():
    env = CSCTorchRLEnv(SMALL, n_copies=3, seed=1, overrides={"mission.duration_s": 10.0})
    check_env_specs(env, seed=2)
    env.set_seed(3)
    td = env.rollout(25, break_when_any_done=False)
    assert td.batch_size == (3, 25)
    done = td["next", "done"][..., 0]
    assert done[:, [9, 19]].all() and done.sum() == 6
    # episodes 0, 1, 2 of stream 3 were flown
    assert env.episode == 2 and env.sim.world_seeds[1] == episode_seeds(3, 2, copy=1)[0]


def test_batched_env_rejects_bad_input():
    with pytest.raises(ValueError, match="obs_mode 'flat'"):
        CSCTorchRLEnv(SMALL, n_copies=2, overrides={"env.obs_mode": "dict"})
    with pytest.raises(ValueError, match="n_copies"):
        CSCTorchRLEnv(SMALL, n_copies=0)
    env = CSCTorchRLEnv(SMALL, n_copies=2, seed=0)
    td = env.reset()
    td["uav", "action"] = torch.full((2, 8, 1), float("nan"))
    with pytest.raises(ValueError, match="copy 0, agent uav_0 is not finite"):
        env.step(td)
    from tensordict import TensorDict
    with pytest.raises(RuntimeError, match="partial '_reset'"):
        env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=(2,)))


def test_private_spec_transform_is_pinned():
    """train/marl/torchrl_env.py uses torchrl's private ``_gym_to_torchrl_spec_transform``: the
    installed torchrl lies in the range the [marl] extra pins, and the function still turns the
    env's spaces into the specs the env declares."""
    import re
    from pathlib import Path

    import gymnasium
    import torchrl
    from torchrl.data import Bounded, Categorical, Unbounded
    from torchrl.envs.libs.gym import _gym_to_torchrl_spec_transform

    tomllib = pytest.importorskip("tomllib")
    root = Path(__file__).resolve().parents[1]
    marl = tomllib.loads((root / "pyproject.toml").read_text())["project"]["optional-dependencies"]["marl"]
    (pin,) = [r for r in marl if r.startswith("torchrl")]
    lo, hi = re.fullmatch(r"torchrl>=([\d.]+),<([\d.]+)", pin).groups()
    version = tuple(int(v) for v in torchrl.__version__.split("+")[0].split(".")[:2])
    assert tuple(map(int, lo.split("."))) <= version < tuple(map(int, hi.split(".")))
    box = _gym_to_torchrl_spec_transform(gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32),
                                         remap_state_to_observation=False)
    assert isinstance(box, Bounded) and box.shape == (3,) and box.dtype == torch.float32
    free = _gym_to_torchrl_spec_transform(gymnasium.spaces.Box(-np.inf, np.inf, (4,), np.float32),
                                          remap_state_to_observation=False)
    assert isinstance(free, Unbounded) and free.shape == (4,)
    cat = _gym_to_torchrl_spec_transform(gymnasium.spaces.Discrete(5), remap_state_to_observation=False,
                                         categorical_action_encoding=True)
    assert isinstance(cat, Categorical) and cat.n == 5
