"""The mission runner: config + design vector + policy + seeds in, metrics and time series out.

Used by everything that flies whole missions (``csc simulate`` / ``compare``, the NSGA-II
problem, evaluation). Several world seeds run as one batch of the core. Policies that act on
the core's state (the scripted ones) never pay for building RL observations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from .config import CSCConfig, DesignConfig
from .core.simulation import MissionMetrics, Simulation

__all__ = ["MissionResult", "run_missions", "observation_builder_for"]


@dataclass
class MissionResult:
    """Outcome of a batch of missions with one design and policy.

    Attributes:
        metrics: one :class:`MissionMetrics` per world seed.
        world_seeds, sensor_seeds: the seeds flown.
        paths: ``(B, K + 1, N, 2)`` positions at every step (if recorded).
        headings: ``(B, K + 1, N)``.
        sim: the simulation at ``t_f`` (maps, targets, layout) for figures.
        wall_time_s: time spent flying.
    """

    metrics: list
    world_seeds: list
    sensor_seeds: list
    paths: Optional[np.ndarray]
    headings: Optional[np.ndarray]
    sim: Simulation
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    def mean(self, name: str) -> float:
        return float(np.mean([getattr(m, name) for m in self.metrics]))


def observation_builder_for(sim: Simulation):
    """The env's observation builder for a simulation (lazy import keeps numba kernels cold)."""
    from .observation import ObservationBuilder

    return ObservationBuilder(sim, sim.cfg.env, speed_max=sim.cfg.bounds.speed_m_s[1])


def run_missions(cfg: CSCConfig, policy, *, design: Optional[DesignConfig] = None,
                 segregated: Optional[bool] = None,
                 world_seeds: Optional[Sequence[int]] = None,
                 sensor_seeds: Optional[Sequence[int]] = None,
                 policy_seed: Optional[int] = None,
                 record_paths: bool = True, progress: bool = False,
                 on_step: Optional[Callable[[Simulation], None]] = None) -> MissionResult:
    """Fly one mission per world seed (as one batch) and return the metrics.

    Args:
        cfg: validated config.
        policy: a :class:`baselines.base.Policy`.
        design: design vector (default ``cfg.mission.design``).
        segregated: default ``cfg.mission.segregated``.
        world_seeds: default ``[cfg.world_seed]``.
        sensor_seeds: default ``cfg.sensor_seed + world_seed`` for each world.
        policy_seed: seed passed to ``policy.reset`` (default the first world seed).
        record_paths: keep the trajectories (for figures).
        progress: show a progress bar over the steps.
        on_step: called as ``on_step(sim)`` after every step (e.g. to keep map snapshots for
            an animation); it must not change the simulation.
    """
    world_seeds = [int(cfg.world_seed)] if world_seeds is None else [int(s) for s in world_seeds]
    if sensor_seeds is None:
        sensor_seeds = [int(cfg.sensor_seed) + s for s in world_seeds]
    sim = Simulation(cfg, batch=len(world_seeds), design=design, segregated=segregated, record=True)
    sim.reset(world_seeds=world_seeds, sensor_seeds=sensor_seeds)
    policy.reset(sim, seed=world_seeds[0] if policy_seed is None else policy_seed)
    builder = None
    if getattr(policy, "uses_observations", False):
        # a learned policy may bring its own observation settings (those it was trained with)
        make = getattr(policy, "observation_builder", None)
        builder = make(sim) if make is not None else observation_builder_for(sim)
    K = sim.n_steps
    paths = headings = None
    if record_paths:
        paths = np.empty((sim.batch, K + 1, sim.n_agents, 2))
        headings = np.empty((sim.batch, K + 1, sim.n_agents))
        paths[:, 0], headings[:, 0] = sim.pos, sim.heading
    steps = range(K)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc="mission", unit="step", leave=False)
    t0 = time.perf_counter()
    for k in steps:
        obs = builder.build() if builder is not None else None
        sim.step(policy.act(sim, obs))
        if record_paths:
            paths[:, k + 1], headings[:, k + 1] = sim.pos, sim.heading
        if on_step is not None:
            on_step(sim)
    wall = time.perf_counter() - t0
    metrics = [sim.metrics(b) for b in range(sim.batch)]
    return MissionResult(metrics=metrics, world_seeds=world_seeds, sensor_seeds=list(sensor_seeds),
                         paths=paths, headings=headings, sim=sim, wall_time_s=wall)
