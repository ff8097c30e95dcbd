"""Shipped presets, found by name from any folder and from an installed wheel.

``--config paper`` (or ``small``, ``paper_nsga2``, ``tiny_nsga2``, ``ppo_small``) names a preset
shipped with the package; a path to a YAML file still works and wins when it exists. The
repository's ``configs/`` folder is the one source of the presets: ``csc_env/config/shipped`` is a
symlink to it, which the wheel and the sdist turn into real copies of the files at build time.

    >>> from csc_env.config.presets import resolve_config
    >>> resolve_config("paper")                  # .../csc_env/config/shipped/paper.yaml

The shipped checkpoints are the training layer's: :mod:`csc_train.shipped`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

from csc_env.config.errors import ConfigError

__all__ = ["presets_dir", "preset_names", "resolve_config"]

_PACKAGE = Path(__file__).resolve().parent


def presets_dir() -> Path:
    """The folder of the shipped presets (``csc_env/config/shipped``, in a checkout the ``configs/``)."""
    here = _PACKAGE / "shipped"
    if here.is_dir():
        return here
    checkout = _PACKAGE.parent.parent / "configs"  # a checkout whose symlink was not made (Windows)
    if checkout.is_dir():
        return checkout
    raise ConfigError(f"the shipped presets are missing from {here}; reinstall csc-env")


def preset_names() -> list[str]:
    """Names of the shipped presets, e.g. ``["paper", "paper_nsga2", "ppo_small", ...]``."""
    return sorted(p.stem for p in presets_dir().glob("*.yaml"))


def _preset_name(source: str) -> "str | None":
    """The preset a string names: ``paper``, ``paper.yaml`` or ``configs/paper.yaml``."""
    p = Path(source)
    parts = p.parts
    if len(parts) == 2 and parts[0] == "configs":
        p = Path(parts[1])
    elif len(parts) != 1:
        return None
    name = p.name[:-5] if p.name.endswith(".yaml") else p.name
    return name if name and "." not in name else None


def resolve_config(source: "Union[str, Path]") -> Path:
    """The YAML file a ``--config`` value means.

    An existing file is used as given. Otherwise ``NAME``, ``NAME.yaml`` and
    ``configs/NAME.yaml`` (the repository's spelling, so commands copied from the README work
    from any folder) name a shipped preset.

    Raises:
        ConfigError: neither a file nor a preset; the message lists the presets.
    """
    path = Path(source)
    if path.is_file():
        return path
    name = _preset_name(str(source))
    if name is not None:
        shipped = presets_dir() / f"{name}.yaml"
        if shipped.is_file():
            return shipped
    raise ConfigError(f"config file not found: {source} (and no shipped preset of that name; "
                      f"presets: {', '.join(preset_names())})")
