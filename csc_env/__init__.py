"""csc-env: multi-agent cooperative search and coverage with UAV teams.

``csc_env.parallel_env(config=..., **overrides)`` returns the PettingZoo ``ParallelEnv``;
``csc_env.env(...)`` the AEC version (both defined in :mod:`csc_env.csc_v0`, the versioned env
module, as PettingZoo names its envs). The simulation core lives in :mod:`csc_env.core`.
"""

from .config import ConfigError, CSCConfig, load_config

__version__ = "0.1.0"

__all__ = ["ConfigError", "CSCConfig", "load_config", "parallel_env", "env", "raw_env", "__version__"]


def __getattr__(name):  # lazy: importing the core must not import pettingzoo
    if name in ("parallel_env", "env", "raw_env", "CSCParallelEnv"):
        from . import csc_v0  # the versioned env module, PettingZoo style

        value = getattr(csc_v0, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'csc_env' has no attribute {name!r}")
