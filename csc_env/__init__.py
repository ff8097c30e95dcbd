"""csc-env: multi-agent cooperative search and coverage with UAV teams.

``csc_env.parallel_env(config=..., **overrides)`` returns the PettingZoo ``ParallelEnv``;
``csc_env.env(...)`` the AEC version. The simulation core lives in :mod:`csc_env.core`.
"""

from .config import ConfigError, CSCConfig, load_config

__version__ = "0.1.0"

__all__ = ["ConfigError", "CSCConfig", "load_config", "parallel_env", "env", "raw_env", "__version__"]


def __getattr__(name):  # lazy: importing the core must not import pettingzoo
    if name in ("parallel_env", "env", "raw_env", "CSCParallelEnv"):
        from . import env as _env_mod

        return getattr(_env_mod, name)
    raise AttributeError(f"module 'csc_env' has no attribute {name!r}")
