"""Atomic result files: a result is either written whole or not at all."""

from __future__ import annotations

import ctypes
import errno
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "write_json", "write_text", "with_path", "os_error_text"]


def _unnamed_file(folder: Path) -> "int | None":
    """An unnamed file in ``folder`` (Linux ``O_TMPFILE``), or ``None`` where unsupported."""
    flag = getattr(os, "O_TMPFILE", None)
    if flag is None or not os.path.isdir("/proc/self/fd"):
        return None
    try:
        return os.open(folder, flag | os.O_RDWR, 0o644)
    except OSError:  # filesystem without O_TMPFILE support
        return None


def _link_fd(fd: int, dst: Path) -> None:
    # linkat(AT_FDCWD, "/proc/self/fd/N", AT_FDCWD, dst, AT_SYMLINK_FOLLOW): give the file a name
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.linkat(-100, f"/proc/self/fd/{fd}".encode(), -100, os.fsencode(dst), 0x400) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err), str(dst))


def with_path(exc: OSError, path: "str | Path") -> OSError:
    """``exc`` itself if it names a file, else the same error naming ``path`` (a write on an open
    file, such as ``ENOSPC``, names none)."""
    if exc.filename is not None or exc.errno is None:
        return exc
    new = type(exc)(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))
    new.__cause__ = exc
    return new


def os_error_text(exc: OSError) -> str:
    """One line for a file error: ``<path>: <cause>`` (``<path> -> <path2>`` for a rename)."""
    why = exc.strerror or (str(exc).splitlines() or [type(exc).__name__])[0]
    if exc.errno == errno.ENAMETOOLONG and exc.filename is not None:  # ENAMETOOLONG: the path is the problem
        name = str(exc.filename)
        shown = name if len(name) <= 120 else f"{name[:60]}...{name[-40:]} ({len(name)} characters)"
        return f"{shown}: {why}"
    if exc.filename is None:
        return why
    where = str(exc.filename) + (f" -> {exc.filename2}" if exc.filename2 is not None else "")
    return f"{where}: {why}"


@contextmanager
def atomic_write(path: "str | Path", mode: str = "w", **kwargs):
    """See :func:`_atomic_write`; an error of the write names ``path`` (:func:`with_path`)."""
    try:
        with _atomic_write(path, mode, **kwargs) as fh:
            yield fh
    except OSError as exc:
        err = with_path(exc, path)
        if err is exc:
            raise
        raise err from exc


@contextmanager
def _atomic_write(path: "str | Path", mode: str = "w", **kwargs):
    """Open a temporary file beside ``path``; on success fsync and rename it onto ``path``.

    A crash or kill part-way leaves the previous file (or none), never a half-written one. On
    Linux the temporary is an unnamed ``O_TMPFILE`` file, given a name only for the instant of
    the rename, so even ``kill -9`` leaves no temporary behind; elsewhere it is a hidden
    ``.<name>.<random>.tmp`` that an exception removes (and a killed run's next start, see
    :func:`csc_env.runs.procs.clean_stale_temporaries`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = _unnamed_file(path.parent)
    if fd is not None:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fchmod(fh.fileno(), 0o644)  # results are meant to be shared, whatever the umask
            os.fsync(fh.fileno())
            tmp = path.parent / f".{path.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp"
            _link_fd(fh.fileno(), tmp)
            try:
                os.replace(tmp, path)
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
        return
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
