"""Optional dependencies by use: one clear line when a command needs an extra that is missing.

The base install (``pip install csc-env``) runs the core, the env, the scripted policies and
``csc simulate / compare / optimize / report``. Learned policies need ``[rl]`` (torch,
stable-baselines3, SuperSuit, TensorBoard), the Ray executor ``[ray]``. Entry points that import
those lazily call :func:`require` first::

    from csc_env.extras import require
    require("rl", "torch", "stable_baselines3")

which raises :class:`MissingExtraError` (a :class:`~csc_env.config.ConfigError`, so the ``csc``
command prints it on one line and exits with status 2).
"""

from __future__ import annotations

import importlib.util

from csc_env.config import ConfigError

__all__ = ["MissingExtraError", "require", "EXTRAS", "EXTRA_MODULES", "install_hint"]

# what each extra is for, and a hint printed after the pip command
EXTRAS = {
    "rl": ("learned policies: csc train, csc evaluate, ppo:PATH",
           "CPU-only torch: first pip install torch --index-url https://download.pytorch.org/whl/cpu"),
    "ray": ("csc optimize --executor ray", ""),
    "marl": ("TorchRL / BenchMARL: csc train --algo mappo|ippo|..., benchmarl:PATH", ""),
    "rllib": ("RLlib: csc train --algo rllib-ppo, rllib:PATH", ""),
}

#: the modules each extra provides (checked by ``require(extra)`` with no modules named)
EXTRA_MODULES = {
    "rl": ("torch", "stable_baselines3"),
    "ray": ("ray",),
    "marl": ("torch", "torchrl", "tensordict", "benchmarl"),
    "rllib": ("torch", "ray.rllib"),
}


class MissingExtraError(ConfigError):
    """A command needs an optional extra that is not installed."""


def install_hint(extra: str) -> str:
    """The one-line message of a missing ``extra``."""
    what, hint = EXTRAS.get(extra, ("", ""))
    msg = f'this needs the [{extra}] extra ({what}): pip install "csc-env[{extra}]"' if what else \
        f'this needs the [{extra}] extra: pip install "csc-env[{extra}]"'
    return f"{msg} ({hint})" if hint else msg


def _found(mod: str) -> bool:
    try:
        return importlib.util.find_spec(mod) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def require(extra: str, *modules: str, what: str = "") -> None:
    """Raise :class:`MissingExtraError` unless every module in ``modules`` can be imported.

    Only looks the modules up (``importlib.util.find_spec``); imports nothing.

    Args:
        extra: the extra that provides them (``"rl"``, ``"ray"``, ...).
        modules: module names, e.g. ``"torch"``, ``"stable_baselines3"`` (default: every module
            of the extra, :data:`EXTRA_MODULES`).
        what: the command or policy that needs it, put in front of the message.
    """
    missing = [m for m in (modules or EXTRA_MODULES.get(extra, ())) if not _found(m)]
    if missing:
        lead = f"{what}: " if what else ""
        raise MissingExtraError(f"{lead}{install_hint(extra)}; not installed: {', '.join(missing)}")
