"""Seeded random turn rates: the floor any controller should beat.

Each step every agent draws ``u ~ U(-psi_dot_max, psi_dot_max)``. The draws of copy ``b`` come
from its own generator, seeded from ``(seed, world_seed_b, sensor_seed_b)``, so a mission's
actions do not depend on which other missions share its batch: the same mission flown alone or
in a batch (with the same policy seed) is the same mission, bit for bit.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from csc_env.core.simulation import Simulation
from csc_env.policy import Policy

__all__ = ["RandomPolicy"]


class RandomPolicy(Policy):
    """I.i.d. uniform turn rates in ``[-psi_dot_max, psi_dot_max]``.

    Args:
        fraction: draw from ``[-f psi_dot_max, f psi_dot_max]`` (``0 < f <= 1``); default 1.
    """

    name = "random"
    uses_observations = False

    def __init__(self, fraction: float = 1.0):
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"fraction must be in (0, 1], got {fraction}")
        self.fraction = float(fraction)
        self._rngs: Optional[list] = None

    def reset(self, sim: Simulation, seed: Optional[int] = None) -> None:
        base = 0 if seed is None else int(seed)
        if base < 0:
            raise ValueError(f"RandomPolicy: seed must be >= 0, got {seed}")
        # user-supplied worlds have no seed: key them as 0, seeded worlds as seed + 1
        keys = [(0 if w is None else int(w) + 1, int(z)) for w, z in zip(sim.world_seeds,
                                                                        sim.sensor_seeds)]
        self._rngs = [np.random.default_rng(np.random.SeedSequence([base, w, z, 0x4A4D]))
                      for w, z in keys]

    def act(self, sim: Simulation, obs: Optional[np.ndarray] = None) -> np.ndarray:
        if self._rngs is None or len(self._rngs) != sim.batch:
            raise RuntimeError("RandomPolicy.act called before reset(sim)")
        umax = self.fraction * sim.cfg.uav.turn_rate_max_rad_s
        return np.stack([rng.uniform(-umax, umax, sim.n_agents) for rng in self._rngs])
