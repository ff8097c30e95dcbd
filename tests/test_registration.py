"""``import csc_env`` registers the env in PettingZoo's registry as ``csc/csc-v0``."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pettingzoo = pytest.importorskip("pettingzoo")
if not hasattr(pettingzoo, "make"):
    pytest.skip("this PettingZoo has no registry (needs 1.27)", allow_module_level=True)

import csc_env  # noqa: E402  (registers csc/csc-v0)
from csc_env.envs import csc_v0  # noqa: E402


def test_import_registers_both_kinds():
    assert csc_env.ENV_ID == "csc/csc-v0"
    assert "csc/csc-v0" in pettingzoo.parallel_registry
    assert "csc/csc-v0" in pettingzoo.aec_registry
    spec = pettingzoo.spec("parallel", "csc/csc-v0")
    assert (spec.namespace, spec.name, spec.version) == ("csc", "csc", 0)
    assert spec.entry_point == "csc_env.envs.csc_v0:parallel_env"
    assert pettingzoo.spec("aec", "csc/csc-v0").entry_point == "csc_env.envs.csc_v0:env"


def test_make_parallel_is_the_env_of_parallel_env():
    """``pettingzoo.make`` passes its keywords on: the same config and seed give the same
    observations and rewards as ``csc_v0.parallel_env``."""
    made = pettingzoo.make("parallel", "csc/csc-v0", config="small", fusion__mode="sum")
    direct = csc_v0.parallel_env("small", fusion__mode="sum")
    assert isinstance(made, csc_v0.CSCParallelEnv)
    assert made.possible_agents == direct.possible_agents == [f"uav_{i}" for i in range(8)]
    assert made.cfg.fusion.mode == "sum"
    o1, _ = made.reset(seed=3)
    o2, _ = direct.reset(seed=3)
    act = {a: np.array([0.5], np.float32) for a in made.agents}
    for _ in range(3):
        o1, r1, *_ = made.step(act)
        o2, r2, *_ = direct.step(act)
    for a in made.agents:
        np.testing.assert_array_equal(o1[a], o2[a])
        assert r1[a] == r2[a]


def test_make_aec_defaults_to_the_paper_setting():
    env = pettingzoo.make("aec", "csc/csc-v0")
    assert isinstance(env, pettingzoo.AECEnv)
    assert len(env.possible_agents) == 16 + 14 + 15 + 9  # Table 4 teams
    env.reset(seed=0)
    assert env.agent_selection == "uav_0"


def test_registration_happens_on_plain_import_without_warnings():
    """A fresh interpreter: ``import csc_env`` alone fills the registry, once, silently."""
    code = ("import warnings; warnings.simplefilter('error'); import csc_env, importlib; "
            "importlib.reload(csc_env); import pettingzoo; "
            "print('csc/csc-v0' in pettingzoo.parallel_registry, 'csc/csc-v0' in pettingzoo.aec_registry)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True"]
