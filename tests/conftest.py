"""Shared test setup: Ray's session folders go into pytest's temp dir and are removed after."""

from __future__ import annotations

import os
import shutil

import pytest


@pytest.fixture(scope="session", autouse=True)
def _ray_temp_dir(tmp_path_factory):
    """Point Ray at a folder under pytest's basetemp (RAY_TMPDIR, read by ``ray.init``) instead
    of the system's ``/tmp/ray``; shut Ray down and delete the folder when the session ends."""
    path = tmp_path_factory.mktemp("ray", numbered=False)
    old = os.environ.get("RAY_TMPDIR")
    os.environ["RAY_TMPDIR"] = str(path)
    yield path
    import sys

    if "ray" in sys.modules:
        ray = sys.modules["ray"]
        if ray.is_initialized():
            ray.shutdown()
    if old is None:
        os.environ.pop("RAY_TMPDIR", None)
    else:
        os.environ["RAY_TMPDIR"] = old
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="session")
def policy_checkpoints(tmp_path_factory):
    """A checkpoint for every policy spec that takes a PATH, at a CI budget, trained once per
    session: ``{"ppo": shipped zip, "benchmarl": tiny MAPPO run, "rllib": tiny PPO run}`` (the
    MARL ones only where their extra is installed)."""
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[1]
    small = root / "configs" / "small.yaml"
    out = {"ppo": root / "train" / "checkpoints" / "ppo_small.zip"}
    base = tmp_path_factory.mktemp("policy_checkpoints")
    try:
        import benchmarl  # noqa: F401

        from train.benchmarl_run import BenchMARLArgs, train_benchmarl

        d = yaml.safe_load((root / "configs" / "benchmarl_small.yaml").read_text())
        d["env_config"] = str(small)
        d["n_envs"] = 2
        d["model"]["num_cells"] = [16]
        d["experiment"].update(
            max_n_iters=1, on_policy_collected_frames_per_batch=240, on_policy_minibatch_size=120,
            on_policy_n_minibatch_iters=1, evaluation_interval=240, evaluation_episodes=1,
            checkpoint_interval=240, keep_checkpoints_num=None, loggers=["csv"])
        path = base / "benchmarl_tiny.yaml"
        path.write_text(yaml.safe_dump(d))
        exp = train_benchmarl(BenchMARLArgs(config=str(path), algo="mappo", name="bm",
                                            runs_dir=str(base / "runs"), progress=False))
        out["benchmarl"] = Path(exp.folder_name)
    except ImportError:
        pass
    try:
        import ray.rllib  # noqa: F401

        from train.rllib_run import RLlibArgs, train_rllib

        d = yaml.safe_load((root / "configs" / "rllib_small.yaml").read_text())
        d["env_config"] = str(small)
        d["max_iters"] = 1
        d["checkpoint_every_iters"] = 1
        d["ppo"].update(train_batch_size=480, minibatch_size=240, num_epochs=1, fcnet_hiddens=[16])
        path = base / "rllib_tiny.yaml"
        path.write_text(yaml.safe_dump(d))
        ray_tmp = tmp_path_factory.mktemp("rl", numbered=True)
        res = train_rllib(RLlibArgs(config=str(path), runs_dir=str(base / "runs"), name="rl",
                                    num_env_runners=1, ray_temp_dir=str(ray_tmp)))
        out["rllib"] = res.checkpoint
    except ImportError:
        pass
    return out
