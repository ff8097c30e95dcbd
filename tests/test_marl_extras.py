"""A command that needs a missing extra fails with one line naming the pip install to run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from csc_env.cli.main import main
from csc_env import extras

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def hide(monkeypatch):
    """Pretend the given top-level modules are not installed."""
    real = importlib.util.find_spec

    def hide_(*names):
        def find_spec(name, *args, **kwargs):
            if name.split(".")[0] in names:
                return None
            return real(name, *args, **kwargs)

        monkeypatch.setattr(importlib.util, "find_spec", find_spec)

    return hide_


@pytest.mark.parametrize("argv,extra,missing", [
    (["train", "--algo", "mappo", "--config", str(ROOT / "configs" / "benchmarl_small.yaml")],
     "marl", "torchrl, tensordict, benchmarl"),
    (["train", "--algo", "rllib-ppo", "--config", str(ROOT / "configs" / "rllib_small.yaml")],
     "rllib", "ray.rllib"),
    (["evaluate", "--policies", "benchmarl:runs/x", "--worlds", "1"], "marl", "torchrl"),
    (["evaluate", "--policies", "rllib:runs/x", "--worlds", "1"], "rllib", "ray.rllib"),
])
def test_missing_extra_is_one_line_with_the_pip_install(argv, extra, missing, hide, capsys):
    hide("torchrl", "tensordict", "benchmarl", "ray")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert missing in err and f'pip install "csc-env[{extra}]"' in err


def test_require_passes_when_installed():
    pytest.importorskip("benchmarl")
    pytest.importorskip("ray.rllib")
    extras.require("marl")
    extras.require("rllib")
