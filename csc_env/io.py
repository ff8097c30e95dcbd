"""Atomic result files: a result is either written whole or not at all."""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "write_json", "write_text"]


@contextmanager
def atomic_write(path: "str | Path", mode: str = "w", **kwargs):
    """Open a temporary file beside ``path``; on success fsync and rename it onto ``path``.

    A crash or kill part-way leaves the previous file (or none), never a half-written one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_json(path: "str | Path", obj: Any, **kwargs) -> None:
    with atomic_write(path) as fh:
        json.dump(obj, fh, indent=2, **kwargs)
        fh.write("\n")


def write_text(path: "str | Path", text: str) -> None:
    with atomic_write(path) as fh:
        fh.write(text)
