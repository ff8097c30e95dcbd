"""Pickled checkpoints checked before they are trusted, with the previous one kept as a fallback.

:func:`save_checkpoint` writes ``<name>.pkl`` (a dill pickle) and its sidecar ``<name>.json``
holding the pickle's size and sha256 (plus any info given), after keeping the checkpoint it
replaces as ``<name>.prev.pkl`` / ``<name>.prev.json``. The order of the writes leaves at least
one verifiable pair at every instant, whatever kills the process:

1. hard-link the current pickle to ``.prev.pkl`` (atomic rename of a link), then its sidecar;
2. write the new pickle (atomically), then the new sidecar.

:func:`load_checkpoint` verifies the size and sha256 recorded in the sidecar *before*
unpickling, falls back to the previous generation with a warning when the latest is damaged
(truncated, emptied, overwritten, hash mismatch, sidecar missing or broken, or an unpickling
error), and raises a one-line :class:`~csc_env.config.ConfigError` when both are bad.

The hash guards against damage, not against an attacker: whoever can write the pickle can
write its sidecar too, and unpickling runs code. Resume only your own runs.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Optional

import dill

from csc_env.config import ConfigError
from csc_env.runs.files import atomic_write, write_json

__all__ = ["save_checkpoint", "load_checkpoint", "verify_checkpoint", "CheckpointWarning"]


class CheckpointWarning(UserWarning):
    """The latest checkpoint was damaged; the previous one was used."""


def _paths(folder: Path, name: str, prev: bool = False) -> tuple[Path, Path]:
    stem = f"{name}.prev" if prev else name
    return folder / f"{stem}.pkl", folder / f"{stem}.json"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def save_checkpoint(folder: "str | Path", state: Any, *, name: str = "checkpoint",
                    info: Optional[dict] = None) -> dict:
    """Pickle ``state`` (dill) to ``folder/<name>.pkl`` with a verified sidecar; keep the previous.

    Returns:
        The sidecar written (``info`` plus ``bytes``, ``sha256``, ``format``).
    """

    folder = Path(folder)
    pkl, side = _paths(folder, name)
    ppkl, pside = _paths(folder, name, prev=True)
    data = dill.dumps(state)
    if pkl.is_file() and side.is_file() and verify_checkpoint(pkl, side) is None:
        tmp = folder / f".{ppkl.name}.link.tmp"
        if tmp.exists():
            tmp.unlink()
        os.link(pkl, tmp)
        os.replace(tmp, ppkl)  # the previous pickle, whole, under its fallback name
        with atomic_write(pside) as fh:
            fh.write(side.read_text())
    meta = {**(info or {}), "file": pkl.name, "bytes": len(data), "sha256": _digest(data),
            "format": "dill"}
    with atomic_write(pkl, "wb") as fh:
        fh.write(data)
    write_json(side, meta)
    return meta


def verify_checkpoint(pkl: Path, side: Path) -> Optional[str]:
    """``None`` if ``pkl`` matches the size and sha256 in ``side``, else why not (a short phrase)."""
    if not pkl.is_file():
        return "missing"
    try:
        meta = json.loads(side.read_text())
    except FileNotFoundError:
        return f"no {side.name} (no integrity hash)"
    except (OSError, ValueError):
        return f"{side.name} is damaged"
    if not isinstance(meta, dict) or "sha256" not in meta or "bytes" not in meta:
        return f"{side.name} holds no integrity hash (written by an older csc-env?)"
    size = pkl.stat().st_size
    if size == 0:
        return "empty"
    if size != meta["bytes"]:
        return f"truncated or overwritten ({size} bytes, {meta['bytes']} expected)"
    if _digest(pkl.read_bytes()) != meta["sha256"]:
        return "sha256 mismatch"
    return None


def _try_load(pkl: Path, side: Path, validate: Optional[Callable[[Any], None]]) -> tuple[Any, dict, Optional[str]]:
    why = verify_checkpoint(pkl, side)
    if why is not None:
        return None, {}, why
    try:
        state = dill.loads(pkl.read_bytes())
        if validate is not None:
            validate(state)
    except Exception as exc:  # noqa: BLE001 - a verified file that still does not load
        first = (str(exc).splitlines() or [""])[0]
        return None, {}, f"does not load ({type(exc).__name__}: {first})"
    return state, json.loads(side.read_text()), None


def load_checkpoint(folder: "str | Path", *, name: str = "checkpoint", what: str = "--resume",
                    validate: Optional[Callable[[Any], None]] = None) -> tuple[Any, dict]:
    """The verified state of ``folder/<name>.pkl``, or of the previous one (with a warning).

    Args:
        validate: called on the unpickled state; raising rejects it like a damaged file.

    Returns:
        ``(state, sidecar)``; ``sidecar["fallback"]`` is True when the previous one was used.

    Raises:
        ConfigError: neither checkpoint is present and intact (one line, naming both).
    """
    folder = Path(folder)
    pkl, side = _paths(folder, name)
    ppkl, pside = _paths(folder, name, prev=True)
    if not pkl.exists() and not ppkl.exists():
        raise ConfigError(f"{what} {folder}: no {pkl.name} there (not a run with checkpoints, or "
                          f"killed before its first checkpoint)")
    state, meta, why = _try_load(pkl, side, validate)
    if why is None:
        return state, {**meta, "fallback": False}
    state, pmeta, pwhy = _try_load(ppkl, pside, validate)
    if pwhy is None:
        warnings.warn(f"{folder / pkl.name} is damaged ({why}); resuming from the previous "
                      f"checkpoint {ppkl.name}", CheckpointWarning, stacklevel=2)
        return state, {**pmeta, "fallback": True}
    raise ConfigError(f"{what} {folder}: {pkl.name} is damaged ({why}) and so is its fallback "
                      f"{ppkl.name} ({pwhy}); the run cannot be resumed")
