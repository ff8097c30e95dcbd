"""RLlib multi-agent PPO on csc-env: a local 2-worker Ray run that saves, loads and evaluates."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("ray.rllib", reason="needs the [rllib] extra")

import torch  # noqa: E402

import csc_env  # noqa: E402
from csc_baselines import make_policy  # noqa: E402
from csc_env.cli.main import main  # noqa: E402
from csc_env.config import ConfigError, load_config  # noqa: E402
from csc_env.experiment.missions import run_missions  # noqa: E402
from tiny_marl import tiny_rllib_config  # noqa: E402
from csc_train.rllib.rllib_run import RLlibArgs, RLlibPolicy, load_rllib_config, train_rllib  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "configs" / "small.yaml"


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _tiny_config(tmp_path: Path) -> Path:
    return tiny_rllib_config(tmp_path)


def _fly_env_with_module(pol: RLlibPolicy, env_cfg, world: int, sensor: int) -> float:
    """An independent path: the PettingZoo env and the module's mean action per UAV."""
    env = csc_env.parallel_env(env_cfg)
    obs, _ = env.reset(options={"world_seed": world, "sensor_seed": sensor})
    while env.agents:
        # every UAV's row in one forward pass, as the runner's batch of one world: a float32
        # matrix product may round differently for another number of rows, and a mission
        # amplifies a last-bit difference in a turn rate to about 1e-6 of f2
        x = torch.as_tensor(np.stack([obs[a] for a in env.agents]))
        with torch.no_grad():
            out = pol.module.forward_inference({"obs": x})["action_dist_inputs"].numpy()
        acts = {a: out[i, :1] for i, a in enumerate(env.agents)}  # the Gaussian's mean
        obs, *_ = env.step(acts)
    return env.metrics["f2"]


def test_rllib_run_on_a_local_two_worker_ray_saves_loads_and_evaluates(tmp_path, tmp_path_factory):
    import ray

    # Ray's session folder inside pytest's temp dir, under a short name: its unix socket paths
    # must stay below 108 bytes
    ray_tmp = tmp_path_factory.mktemp("ray", numbered=True)
    res = train_rllib(RLlibArgs(config=str(_tiny_config(tmp_path)), runs_dir=str(tmp_path / "runs"),
                                name="run", ray_temp_dir=str(ray_tmp)))
    assert not ray.is_initialized()  # the instance it started is shut down
    assert any(p.name.startswith("session_") for p in ray_tmp.iterdir())  # Ray lived here
    assert res.n_env_runners == 2 and res.iterations == 2 and len(res.history) == 2
    assert res.history[1]["env_steps"] > res.history[0]["env_steps"] > 0
    ck = res.checkpoint
    assert ck == tmp_path / "runs" / "run" / "checkpoint"
    assert (ck / "csc_policy.json").is_file() and not ck.with_name("checkpoint.tmp").exists()
    assert (ck / "learner_group" / "learner" / "rl_module" / "shared").is_dir()

    pol = make_policy(f"rllib:{ck}", load_config(SMALL))
    assert isinstance(pol, RLlibPolicy) and pol.observation["obs_window"] == 11
    cfg = load_config(SMALL)
    env_cfg = load_config(SMALL, overrides={"env.obs_window": 11})
    for w, z in zip([5, 6], [1, 2]):
        m, = run_missions(cfg, pol, world_seeds=[w], sensor_seeds=[z]).metrics  # one world per batch
        assert m.f2 == pytest.approx(_fly_env_with_module(pol, env_cfg, w, z), rel=1e-6)

    rc = main(["evaluate", "--config", str(SMALL), "--policies", f"rllib:{ck},lawnmower",
               "--worlds", "2", "--out", str(tmp_path / "eval"), "--no-progress"])
    assert rc == 0 and f"rllib:{ck}" in (tmp_path / "eval" / "summary.csv").read_text()


def test_unreachable_ray_address_fails_with_one_line(tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc = main(["train", "--algo", "rllib-ppo", "--config", str(_tiny_config(tmp_path)),
               "--runs-dir", str(tmp_path / "runs"), "--address", f"127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and f"cannot reach the Ray cluster at 127.0.0.1:{port}" in err
    with pytest.raises(ConfigError, match="--address must be host:port"):
        train_rllib(RLlibArgs(config=str(_tiny_config(tmp_path)), runs_dir=str(tmp_path),
                              address="nowhere"))


def test_rllib_config_is_validated(tmp_path):
    rc, cfg = load_rllib_config(ROOT / "configs" / "rllib_small.yaml")
    assert rc.num_env_runners == 2 and cfg.env.obs_window == 11
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"env_config": str(SMALL), "ppo": {"lr": -1}}))
    with pytest.raises(ConfigError, match="ppo.lr"):
        load_rllib_config(bad)
    with pytest.raises(ConfigError, match="RLlib checkpoint not found"):
        make_policy(f"rllib:{tmp_path}")
