"""The policy interface shared by scripted and learned controllers.

A policy maps the state of a :class:`~csc_env.core.Simulation` (all copies of a batch) to turn
rates. Scripted policies act on the core's state directly, so missions flown by them never
pay for building RL observations; learned policies set ``uses_observations = True`` and get
the env's observations ``(B, N, obs_dim)`` as well. A policy with its own observation settings
(a learned one trained with another ``env.obs_window``) also defines
``observation_builder(sim)``, which the mission runner then uses instead of the config's.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Optional

import numpy as np

from csc_env.core.simulation import Simulation

__all__ = ["Policy"]


class Policy(ABC):
    """Base class of every controller.

    Subclasses implement :meth:`act`; :meth:`reset` is called once per mission (after
    ``sim.reset()``) with a seed for any randomness of the policy itself.
    """

    name: str = "policy"
    uses_observations: bool = False

    def reset(self, sim: Simulation, seed: Optional[int] = None) -> None:
        """Prepare for a new mission of ``sim`` (all copies)."""

    @abstractmethod
    def act(self, sim: Simulation, obs: Optional[np.ndarray] = None) -> np.ndarray:
        """Turn rates ``(B, N)`` in rad/s for the next step (clipped by the core, eq. 10)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
