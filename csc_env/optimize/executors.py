"""Executors that evaluate a whole population of design vectors, in row order.

Three interchangeable back ends, all with ``evaluate(X, world_seeds) -> list[dict]`` (one
:func:`~csc_env.optimize.problem.evaluate_design` result per row of ``X``, in the order of ``X``)
and ``evaluate_each(X, seed_lists)`` (row ``i`` flown on its own ``seed_lists[i]``: the worlds
adaptive replication adds to each design):

* :class:`SerialExecutor`: in this process;
* :class:`ProcessExecutor`: a ``concurrent.futures`` process pool (``spawn`` context, so it is
  safe wherever numba and torch are loaded); each worker builds its config and policy once, in
  the pool initializer;
* :class:`RayExecutor`: Ray tasks (optional extra ``csc-env[ray]``), on a local instance or, with
  ``address``, an existing cluster.

Missions are deterministic by seed and each result depends only on ``(cfg, policy, x, seeds)``,
so results are identical whatever the executor and worker count.
"""

from __future__ import annotations

import json
import os
from typing import Any, Optional, Sequence

import numpy as np

from csc_env.config import ConfigError, CSCConfig, config_to_dict, load_config
from csc_env.extras import require
from csc_env.optimize.problem import evaluate_design
from csc_env.policy import make_policy
from csc_env.runs.pool import THREAD_VARS, TaskPool
from csc_env.runs.procs import connect_ray, start_local_ray

__all__ = ["SerialExecutor", "ProcessExecutor", "RayExecutor", "make_executor"]

# per-process cache: (config json, policy spec) -> (cfg, policy)
_WORKER_CACHE: dict[tuple[str, str], tuple[CSCConfig, Any]] = {}


def _worker_setup(cfg_dict: dict, policy_spec: str):
    key = (json.dumps(cfg_dict, sort_keys=True), policy_spec)
    hit = _WORKER_CACHE.get(key)
    if hit is None:

        cfg = load_config(cfg_dict)
        hit = _WORKER_CACHE[key] = (cfg, make_policy(policy_spec, cfg))
    return hit


_CURRENT: Optional[tuple[dict, str]] = None
RAY_CONNECT_TIMEOUT_S = 30.0


def _pool_init(cfg_dict: dict, policy_spec: str) -> None:
    global _CURRENT
    _CURRENT = (cfg_dict, policy_spec)
    _worker_setup(cfg_dict, policy_spec)


def _pool_task(args) -> dict:
    x, seeds = args

    cfg, policy = _worker_setup(*_CURRENT)
    return evaluate_design(cfg, policy, x, seeds)


class SerialExecutor:
    """Evaluate designs one after another in this process."""

    name = "serial"
    workers = 1

    def __init__(self, cfg: CSCConfig, policy_spec: str):
        self.cfg_dict = config_to_dict(cfg)
        self.policy_spec = policy_spec

    def evaluate(self, X: np.ndarray, world_seeds: Sequence[int]) -> list[dict]:
        X = np.asarray(X, float)
        return self.evaluate_each(X, [world_seeds] * len(X))

    def evaluate_each(self, X: np.ndarray, seed_lists: Sequence[Sequence[int]]) -> list[dict]:
        cfg, policy = _worker_setup(self.cfg_dict, self.policy_spec)
        return [evaluate_design(cfg, policy, x, seeds) for x, seeds in zip(np.asarray(X, float), seed_lists)]

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class ProcessExecutor(SerialExecutor):
    """A pool of ``workers`` spawned processes; ``map`` keeps the row order.

    Each worker limits numba/BLAS to one thread, so ``workers`` processes use ``workers`` cores.
    """

    name = "process"

    def __init__(self, cfg: CSCConfig, policy_spec: str, workers: int = 2):
        super().__init__(cfg, policy_spec)
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self._pool: Optional[TaskPool] = None

    def evaluate_each(self, X: np.ndarray, seed_lists: Sequence[Sequence[int]]) -> list[dict]:
        X = np.asarray(X, float)
        if self.workers == 1:
            return super().evaluate_each(X, seed_lists)
        if self._pool is None:
            self._pool = TaskPool(self.workers, initializer=_pool_init,
                                  initargs=(self.cfg_dict, self.policy_spec),
                                  warm_config=load_config(self.cfg_dict))
        tasks = [(x.tolist(), [int(s) for s in seeds]) for x, seeds in zip(X, seed_lists)]
        return list(self._pool.imap(_pool_task, tasks))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None


def _ray_task(cfg_dict: dict, policy_spec: str, x, seeds) -> dict:
    cfg, policy = _worker_setup(cfg_dict, policy_spec)
    return evaluate_design(cfg, policy, x, seeds)


class RayExecutor(SerialExecutor):
    """Ray tasks, one per design; ``ray.get`` of the task list keeps the row order.

    Args:
        address: join this cluster (``ray.init(address=...)``, e.g. ``"auto"`` or
            ``"ray://head:10001"``); ``None`` starts a local instance with ``workers`` CPUs on
            127.0.0.1 only (:func:`csc_env.runs.procs.start_local_ray`), or uses the one
            already running in this process.
        workers: CPUs of a local instance (ignored when joining a cluster).
    """

    name = "ray"

    def __init__(self, cfg: CSCConfig, policy_spec: str, workers: int = 2, address: Optional[str] = None):
        super().__init__(cfg, policy_spec)

        require("ray", "ray")
        import ray
        self._ray = ray
        self.workers = int(workers)
        self.address = address
        self._started = False
        if not ray.is_initialized():
            env = {"env_vars": {v: "1" for v in THREAD_VARS}}

            if address:  # a probe and a timeout: an unreachable cluster is a one-line error
                connect_ray(address, timeout_s=RAY_CONNECT_TIMEOUT_S, runtime_env=env, log_to_driver=False)
            else:
                for var, val in env["env_vars"].items():
                    os.environ.setdefault(var, val)  # a local instance inherits this environment
                start_local_ray(self.workers)  # on 127.0.0.1 only
            self._started = True
        self._remote = ray.remote(num_cpus=1)(_ray_task)
        self._cfg_ref = ray.put(self.cfg_dict)

    def evaluate_each(self, X: np.ndarray, seed_lists: Sequence[Sequence[int]]) -> list[dict]:
        refs = [self._remote.remote(self._cfg_ref, self.policy_spec, x.tolist(), [int(s) for s in seeds])
                for x, seeds in zip(np.asarray(X, float), seed_lists)]
        return list(self._ray.get(refs))

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


def make_executor(kind: str, cfg: CSCConfig, policy_spec: str, workers: int = 1,
                  address: Optional[str] = None):
    """An executor by name: ``serial``, ``process`` (``workers`` processes) or ``ray``."""
    if address and kind != "ray":
        raise ConfigError("--address joins a Ray cluster: use it with --executor ray")
    if kind == "serial":
        return SerialExecutor(cfg, policy_spec)
    if kind == "process":
        return ProcessExecutor(cfg, policy_spec, workers=workers)
    if kind == "ray":
        return RayExecutor(cfg, policy_spec, workers=workers, address=address)
    raise ConfigError(f"unknown executor {kind!r}; choose serial, process or ray")
