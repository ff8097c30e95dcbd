"""Shipped checkpoints (``train/checkpoints/*.zip``), found by name from any folder and from an
installed wheel: ``ppo:ppo_small`` and the ``learned`` policies resolve through here.

    >>> shipped_checkpoint("ppo_small")          # .../csc_train/checkpoints/ppo_small.zip
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

from csc_env.config import ConfigError

__all__ = ["checkpoints_dir", "checkpoint_names", "shipped_checkpoint", "resolve_checkpoint"]


def checkpoints_dir() -> Path:
    """The folder of the shipped checkpoints (``train/checkpoints``, installed as
    ``csc_train/checkpoints``)."""
    return Path(__file__).resolve().parent / "checkpoints"


def checkpoint_names() -> list[str]:
    """Names of the shipped checkpoints, e.g. ``["ppo_small"]``."""
    d = checkpoints_dir()
    return sorted(p.stem for p in d.glob("*.zip")) if d.is_dir() else []


def shipped_checkpoint(name: str) -> Path:
    """The path of a shipped checkpoint by name (``"ppo_small"`` or ``"ppo_small.zip"``).

    Raises:
        ConfigError: no such checkpoint; the message lists the shipped ones.
    """
    stem = name[:-4] if name.endswith(".zip") else name
    path = checkpoints_dir() / f"{stem}.zip"
    if "/" in stem or not path.is_file():
        raise ConfigError(f"no shipped checkpoint {name!r}; shipped: {', '.join(checkpoint_names()) or 'none'}")
    return path


def resolve_checkpoint(source: "Union[str, Path]") -> Path:
    """The checkpoint a ``ppo:`` spec means: an existing file as given, else a shipped one by
    ``NAME``, ``NAME.zip`` or ``train/checkpoints/NAME.zip``; otherwise ``source`` unchanged (the
    loader then reports the missing file)."""
    path = Path(source)
    if path.is_file():
        return path
    parts = path.parts
    if len(parts) == 3 and parts[:2] == ("train", "checkpoints"):
        parts = parts[2:]
    if len(parts) == 1:
        stem = parts[0][:-4] if parts[0].endswith(".zip") else parts[0]
        shipped = checkpoints_dir() / f"{stem}.zip"
        if shipped.is_file():
            return shipped
    return path
