"""csc-env: multi-agent cooperative search and coverage with UAV teams.

``csc_env.parallel_env(config=..., **overrides)`` returns the PettingZoo ``ParallelEnv``;
``csc_env.env(...)`` the AEC version (both defined in :mod:`csc_env.envs.csc_v0`, the versioned env
module, as PettingZoo names its envs). The simulation core lives in :mod:`csc_env.core`.

Importing the package registers the env in PettingZoo's registry as ``csc/csc-v0`` (as mpe2
does), so ``pettingzoo.make("parallel", "csc/csc-v0", config="small")`` and
``pettingzoo.make("aec", "csc/csc-v0")`` build it; the entry points are strings, so nothing of
the env module is imported until ``make`` is called.
"""

from csc_env.config import ConfigError, CSCConfig, load_config

__version__ = "0.1.0"

ENV_ID = "csc/csc-v0"
"""The env's id in PettingZoo's registry."""

__all__ = ["ENV_ID", "ConfigError", "CSCConfig", "load_config", "parallel_env", "env", "raw_env", "__version__"]


def __getattr__(name):  # lazy: the env module loads on first use (the registry holds strings)
    if name in ("parallel_env", "env", "raw_env", "CSCParallelEnv"):
        from csc_env.envs import csc_v0  # the versioned env module, PettingZoo style

        value = getattr(csc_v0, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'csc_env' has no attribute {name!r}")


def _register() -> None:
    """Add ``csc/csc-v0`` to PettingZoo's AEC and parallel registries (once)."""
    try:
        import pettingzoo
        from pettingzoo import register
    except ImportError:  # pettingzoo < 1.27 has no registry; the env itself still works
        return
    for kind, entry in (("parallel", "csc_env.envs.csc_v0:parallel_env"), ("aec", "csc_env.envs.csc_v0:env")):
        if ENV_ID not in (pettingzoo.parallel_registry if kind == "parallel" else pettingzoo.aec_registry):
            register(kind, ENV_ID, entry_point=entry)


_register()
