"""What fixes a policy's observations (window sizes, speed normalisation): a light leaf module, so
the policy interface can name it without loading the observation kernels."""

from __future__ import annotations

from dataclasses import dataclass

from csc_env.config import CSCConfig

__all__ = ["ObservationSettings"]


@dataclass(frozen=True)
class ObservationSettings:
    """What fixes a learned policy's observation: window sizes and normalisation constants.

    Attributes:
        env: the env section (``obs_window``, ``obs_coarse``) the observations are built with.
        speed_max: the speed that normalises ``v`` in the state vector (m/s).
    """

    env: object
    speed_max: float

    @classmethod
    def of_config(cls, cfg: CSCConfig) -> "ObservationSettings":
        """The settings a config gives its env: its ``env`` section and ``bounds.speed_m_s[1]``."""
        return cls(env=cfg.env, speed_max=float(cfg.bounds.speed_m_s[1]))
