"""Optional dependency groups: a clear one-line error when an extra is not installed.

``require("marl")`` imports nothing itself; it checks that the modules of the ``[marl]`` extra
(TorchRL, TensorDict, BenchMARL) import, else raises :class:`MissingExtra` whose message is the
``pip install`` to run. The ``csc`` command line prints it as one line (exit status 2).
"""

from __future__ import annotations

import importlib.util

from csc_env.config import ConfigError

__all__ = ["MissingExtra", "require", "EXTRAS"]

#: extra name -> modules it provides
EXTRAS = {
    "marl": ("torchrl", "tensordict", "benchmarl"),
    "rllib": ("ray.rllib",),
}


class MissingExtra(ConfigError):
    """An optional dependency group is not installed; the message names the pip install."""


def require(extra: str, *, what: str = "") -> None:
    """Raise :class:`MissingExtra` unless every module of ``extra`` is importable."""
    missing = []
    for mod in EXTRAS[extra]:
        try:
            found = importlib.util.find_spec(mod) is not None
        except ModuleNotFoundError:  # a parent package is missing
            found = False
        if not found:
            missing.append(mod)
    if missing:
        need = f" for {what}" if what else ""
        raise MissingExtra(f"{', '.join(missing)} not installed{need}: "
                           f"pip install 'csc-env[{extra}]'")
