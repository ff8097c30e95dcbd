"""Compile the kernels a command needs before it needs them (cold start, ``docs/core.md``)."""

from __future__ import annotations

import time

import numpy as np

from csc_env.config import CSCConfig
from csc_env.core.simulation import Simulation

__all__ = ["warmup"]


def warmup(cfg: CSCConfig, *, voronoi_owner: bool = False) -> float:
    """Compile, or load from numba's disk cache, every kernel a mission of ``cfg`` runs.

    One step of a one-copy simulation: the kinematics, the sensing kernel of the config's map
    storage (shared or per agent) and the Voronoi masses and centroids; with
    ``voronoi_owner`` the owner map too (figures). Prints the one-line compile notice when
    something has to be compiled. Call it once in a parent process before starting a pool of
    spawned workers: they then load the kernels from the cache instead of each compiling them.

    Returns:
        The seconds it took (about 0.1 s when everything is cached).
    """
    t0 = time.perf_counter()
    sim = Simulation(cfg, batch=1, record=False)
    sim.reset(world_seeds=[0], sensor_seeds=[0])
    sim.voronoi_moments()
    sim.step(np.zeros((1, sim.n_agents)))
    if voronoi_owner:
        sim.voronoi_owner()
    return time.perf_counter() - t0
