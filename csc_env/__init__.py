"""csc-env: multi-agent cooperative search and coverage with UAV teams.

``csc_env.parallel_env(config=..., **overrides)`` returns the PettingZoo ``ParallelEnv``;
``csc_env.env(...)`` the AEC version. The simulation core lives in :mod:`csc_env.core`.
"""

from .config import ConfigError, CSCConfig, load_config

__version__ = "0.1.0"

__all__ = ["ConfigError", "CSCConfig", "load_config", "parallel_env", "env", "raw_env", "__version__"]


def __getattr__(name):  # lazy: importing the core must not import pettingzoo
    if name in ("parallel_env", "env", "raw_env", "CSCParallelEnv"):
        # import_module, not `from . import env`: that would look up `env` here and recurse
        import importlib

        _env_mod = importlib.import_module(".env", __name__)
        value = getattr(_env_mod, name)
        globals()[name] = value  # `csc_env.env` is the AEC constructor, not the submodule
        return value
    raise AttributeError(f"module 'csc_env' has no attribute {name!r}")
