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
from tqdm.auto import tqdm

from csc_env.config import CSCConfig, DesignConfig
from csc_env.core.simulation import Simulation
from csc_env.envs.observation import observation_builder_for
from csc_env.envs.settings import ObservationSettings
from csc_env.policy import SimView

__all__ = ["MissionResult", "run_missions", "default_sensor_seeds", "DEFAULT_POLICY_SEED"]

#: The policy seed of every mission unless one is given (never derived from the batch).
DEFAULT_POLICY_SEED = 0


def default_sensor_seeds(cfg: CSCConfig, world_seeds: Sequence[int]) -> list:
    """Sensor seed of each world when none is given: ``cfg.sensor_seed + world_seed``."""
    return [int(cfg.sensor_seed) + int(w) for w in world_seeds]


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
        policy: a :class:`csc_env.policy.Policy`; it sees a read-only
            :class:`~csc_env.policy.SimView` of the simulation (no targets).
        design: design vector (default ``cfg.mission.design``).
        segregated: default ``cfg.mission.segregated``.
        world_seeds: default ``[cfg.world_seed]``.
        sensor_seeds: default ``cfg.sensor_seed + world_seed`` for each world.
        policy_seed: seed passed to ``policy.reset`` (default :data:`DEFAULT_POLICY_SEED`,
            0); policies key their randomness per copy from it and the copy's seeds, so world
            ``w``'s mission is the same alone, in any batch and in any worker.
        record_paths: keep the trajectories (for figures).
        progress: show a progress bar over the steps.
        on_step: called as ``on_step(sim)`` after every step (e.g. to keep map snapshots for
            an animation); it must not change the simulation.
    """

    world_seeds = [int(cfg.world_seed)] if world_seeds is None else [int(s) for s in world_seeds]
    # explicit per-world seeds: never the core's batch-position defaults
    sensor_seeds = (default_sensor_seeds(cfg, world_seeds) if sensor_seeds is None
                    else [int(s) for s in sensor_seeds])
    if len(sensor_seeds) != len(world_seeds):
        raise ValueError(f"sensor_seeds: {len(sensor_seeds)} seeds for {len(world_seeds)} worlds")
    policy_seed = DEFAULT_POLICY_SEED if policy_seed is None else int(policy_seed)
    sim = Simulation(cfg, batch=len(world_seeds), design=design, segregated=segregated, record=True)
    sim.reset(world_seeds=world_seeds, sensor_seeds=sensor_seeds)
    view = SimView(sim)  # what the policy sees: read-only, no targets
    policy.reset(view, seed=policy_seed)
    builder = None
    if getattr(policy, "uses_observations", False):
        # a learned policy may bring its own observation settings (those it was trained with)
        get = getattr(policy, "observation_settings", None)
        settings = get(cfg) if get is not None else ObservationSettings.of_config(cfg)
        builder = observation_builder_for(sim, settings)
    K = sim.n_steps
    paths = headings = None
    if record_paths:
        paths = np.empty((sim.batch, K + 1, sim.n_agents, 2))
        headings = np.empty((sim.batch, K + 1, sim.n_agents))
        paths[:, 0], headings[:, 0] = sim.pos, sim.heading
    steps = range(K)
    if progress:

        steps = tqdm(steps, desc="mission", unit="step", leave=False)
    t0 = time.perf_counter()
    for k in steps:
        obs = builder.build() if builder is not None else None
        sim.step(policy.act(view, obs))
        if record_paths:
            paths[:, k + 1], headings[:, k + 1] = sim.pos, sim.heading
        if on_step is not None:
            on_step(sim)
    wall = time.perf_counter() - t0
    metrics = [sim.metrics(b) for b in range(sim.batch)]
    return MissionResult(metrics=metrics, world_seeds=world_seeds, sensor_seeds=list(sensor_seeds),
                         paths=paths, headings=headings, sim=sim, wall_time_s=wall,
                         extra={"policy_seed": policy_seed})
