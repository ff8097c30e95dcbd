"""Shared test setup: Ray's session folders go into pytest's temp dir and are removed after."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

# Every Ray instance a test starts (ray.init, ray start) keeps all its addresses on 127.0.0.1:
# set before any test module imports ray (Ray reads it at import). The project's own local Ray
# does this itself (csc_env.runs.procs.start_local_ray); tests/test_ray_cluster.py checks that
# without this variable.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


@pytest.fixture(scope="session", autouse=True)
def _ray_temp_dir():
    """Point Ray at a folder of this session's own (RAY_TMPDIR, read by ``ray.init``) instead
    of the system's ``/tmp/ray``; shut Ray down and delete the folder when the session ends.

    The folder is a short one directly in the system's temp dir, not under pytest's basetemp:
    Ray's socket paths (``.../session_<date>_<pid>/sockets/plasma_store``) must fit in the 107
    bytes of an ``AF_UNIX`` address, and a basetemp with pytest-xdist's ``popen-gwN`` in it
    does not leave room."""
    path = Path(tempfile.mkdtemp(prefix="csc-ray-"))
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
    MARL ones only where their extra is installed), and the seed policy of ``planner-seeded``."""
    from tiny_marl import ROOT, tiny_benchmarl_config, tiny_rllib_config

    out = {"ppo": ROOT / "train" / "checkpoints" / "ppo_small.zip",
           # the planner seeded by a policy takes a spec, not a path: random's rollouts are
           # keyed per copy by the mission's seeds and the policy seed
           "planner-seeded": "random"}
    base = tmp_path_factory.mktemp("policy_checkpoints")
    try:
        import benchmarl  # noqa: F401

        from csc_train.marl.benchmarl_run import BenchMARLArgs, train_benchmarl

        path = tiny_benchmarl_config(base, iters=1, evaluation_episodes=1)
        exp = train_benchmarl(BenchMARLArgs(config=str(path), algo="mappo", name="bm",
                                            runs_dir=str(base / "runs"), progress=False))
        out["benchmarl"] = Path(exp.folder_name)
    except ImportError:
        pass
    try:
        import ray.rllib  # noqa: F401

        from csc_train.rllib.rllib_run import RLlibArgs, train_rllib

        path = tiny_rllib_config(base, iters=1)
        ray_tmp = tmp_path_factory.mktemp("rl", numbered=True)
        res = train_rllib(RLlibArgs(config=str(path), runs_dir=str(base / "runs"), name="rl",
                                    num_env_runners=1, ray_temp_dir=str(ray_tmp)))
        out["rllib"] = res.checkpoint
    except ImportError:
        pass
    return out
