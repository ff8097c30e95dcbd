"""Run folders are owned: one live run per folder, a status marker, finals written as one unit.

A run (``csc optimize``, ``csc train``, ``csc simulate``, ...) opens its output folder as a
:class:`RunFolder`:

* **lock**: an exclusive ``fcntl.flock`` on ``lock.json`` for the run's whole life. The kernel
  drops the lock when the process dies (even by ``kill -9``), so there are no stale locks; the
  file records the holder's PID, host, start time and command, and a second run into the folder
  fails at once with :class:`RunLockedError` naming them.
* **status**: ``status.json``, written atomically: ``running``, ``finished``, ``failed`` or
  ``interrupted``, with timestamps. A ``running`` status whose lock nobody holds is a run that
  was killed; readers report it as such.
* **finals**: :meth:`RunFolder.finish` writes ``manifest.json`` (each final file's size and
  sha256) and then the ``finished`` status, so a reader knows exactly which files belong
  together. :meth:`RunFolder.begin_resume` (a resume or an extension) marks the run ``running``
  and removes the previous finals before any work, so a killed extension never leaves an old
  front beside a newer checkpoint.
* **reuse**: a fresh run refuses a folder holding another run's files unless the user asked to
  reuse it (``reuse=True``); then the old run's files go first.

Readers call :func:`open_finished_run`, which refuses an unfinished, failed, interrupted, killed
or stale run with a one-line :class:`~csc_env.config.ConfigError`. :func:`check_out_dir` checks
an ``--out`` before any computation.

Example::

    with RunFolder(out, kind="optimize").open(fresh=True) as run:
        ...                                   # work; write files with csc_env.runs.files
        run.finish(["pareto.csv", "summary.json"])
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import socket
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence

from csc_env.config import ConfigError
from csc_env.runs.files import os_error_text, with_path, write_json
from csc_env.runs.procs import Terminated, clean_stale_temporaries

__all__ = ["RunFolder", "RunLockedError", "FinishedRun", "open_finished_run", "check_out_dir",
           "open_results_folder", "check_run_kind", "read_status", "sha256_file", "LOCK_FILE", "STATUS_FILE", "MANIFEST_FILE"]

LOCK_FILE = "lock.json"
STATUS_FILE = "status.json"
MANIFEST_FILE = "manifest.json"
STATES = ("running", "finished", "failed", "interrupted")


class RunLockedError(ConfigError):
    """Another live process holds the run folder."""


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def sha256_file(path: "str | Path", chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def check_out_dir(path: "str | Path", *, flag: str = "--out", create: bool = True) -> Path:
    """Check that ``path`` can be an output folder, before any computation; return it.

    Raises:
        ConfigError: ``path`` (or a parent) is an existing non-folder, or the folder cannot be
            created or written (probed with a real file, so it holds for root too).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{flag} {p}: is an existing file, not a folder")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{flag} {p}: {parent} is a file, not a folder")
            break
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"{flag} {p}: cannot create the folder ({exc.strerror or exc})") from None
        probe = p / f".csc-write-probe.{os.getpid()}.tmp"
        try:
            with open(probe, "wb") as fh:
                fh.write(b"ok")
        except OSError as exc:
            raise ConfigError(f"{flag} {p}: folder is not writable ({exc.strerror or exc})") from None
        finally:
            try:
                probe.unlink()
            except OSError:
                pass
    return p


def read_status(folder: "str | Path") -> Optional[dict]:
    """The folder's ``status.json`` as a dict, ``None`` if absent; a damaged one reads as ``{}``."""
    p = Path(folder) / STATUS_FILE
    if not p.is_file():
        return None
    try:
        s = json.loads(p.read_text())
    except (OSError, ValueError):
        return {}
    return s if isinstance(s, dict) else {}


def _holder(folder: Path) -> Optional[dict]:
    """The lock holder's record if a live process holds the folder's lock, else ``None``."""
    lock = folder / LOCK_FILE
    if not lock.is_file():
        return None
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            return _lock_record(lock)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _lock_record(lock: Path) -> dict:
    """The live holder's record in ``lock.json`` (``{}`` if unreadable or not a mapping)."""
    try:
        rec = json.loads(lock.read_text() or "{}")
    except (OSError, ValueError):
        rec = {}
    return rec if isinstance(rec, dict) else {}


def _describe_holder(rec: dict) -> str:
    pid = rec.get("pid", "?")
    host = rec.get("host")
    started = rec.get("started_at", "an unknown time")
    cmd = rec.get("command")
    where = f" on {host}" if host and host != socket.gethostname() else ""
    return f"PID {pid}{where}, started {started}" + (f": {cmd}" if cmd else "")


class RunFolder:
    """Exclusive ownership of one run folder (see the module docstring).

    Args:
        path: the folder (created on :meth:`open`).
        kind: what runs here (``"optimize"``, ``"train"``, ...), recorded in the status.
        command: the command line recorded in the lock and status (default ``sys.argv``).
        outputs: glob patterns of the files this kind of run writes; with ``reuse`` they are
            deleted even when the old run left no manifest (a run from before run folders).
    """

    def __init__(self, path: "str | Path", *, kind: str = "run", command: Optional[str] = None,
                 outputs: Sequence[str] = (), temp_dirs: Sequence[str] = ()):
        self.path = Path(path)
        self.kind = kind
        self.command = command if command is not None else " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
        self.outputs = tuple(outputs)
        self.temp_dirs = tuple(temp_dirs)  # sub-folders where a killed run may leave temporaries
        self._fd: Optional[int] = None
        self._created = False  # the folder did not exist before acquire()
        self._opened = False   # this process has written the run's status
        self.started_at: Optional[str] = None

    # ------------------------------------------------------------------ lock
    @property
    def locked(self) -> bool:
        return self._fd is not None

    def acquire(self) -> "RunFolder":
        """Take the folder's lock, or raise :class:`RunLockedError` naming the live holder."""
        if self._fd is not None:
            return self
        self._created = not self.path.exists()
        check_out_dir(self.path)
        lock = self.path / LOCK_FILE
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            raise RunLockedError(f"{self.path} is in use by another run ({_describe_holder(_lock_record(lock))}); "
                                 f"wait for it, stop it, or use another folder") from None
        self._fd = fd
        self.started_at = _now()
        rec = {"pid": os.getpid(), "host": socket.gethostname(), "started_at": self.started_at,
               "command": self.command, "kind": self.kind}
        try:
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, (json.dumps(rec) + "\n").encode(), 0)
            except OSError as exc:  # a full disk: name the file
                err = with_path(exc, lock)
                if err is exc:
                    raise
                raise err from exc

            # ours now: no live writer can own a temporary here
            clean_stale_temporaries(self.path, self.temp_dirs)
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        if self._fd is not None:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    def _require_lock(self) -> None:
        if self._fd is None:
            raise RuntimeError(f"RunFolder({self.path}): acquire() the folder first")

    def check_present(self) -> None:
        """Raise ``FileNotFoundError`` naming the folder if it was removed (or its lock file
        deleted) while this run held it: writing on would recreate a folder without its run."""
        if self._fd is not None and os.fstat(self._fd).st_nlink == 0:
            raise FileNotFoundError(errno.ENOENT, "the run folder was removed while the run was "
                                    "using it", str(self.path))

    # ------------------------------------------------------------------ status
    def status(self) -> Optional[dict]:
        return read_status(self.path)

    def set_status(self, state: str, **extra: Any) -> dict:
        """Write ``status.json`` atomically (``running``/``finished``/``failed``/``interrupted``)."""
        self._require_lock()
        self.check_present()
        if state not in STATES:
            raise ValueError(f"state must be one of {STATES}, got {state!r}")
        old = read_status(self.path) or {}
        rec = {"state": state, "kind": self.kind, "pid": os.getpid(), "host": socket.gethostname(),
               "command": self.command, "created_at": old.get("created_at", self.started_at),
               "started_at": self.started_at, "updated_at": _now()}
        if state in ("finished", "failed", "interrupted"):
            rec["ended_at"] = rec["updated_at"]
        rec.update(extra)
        write_json(self.path / STATUS_FILE, rec)
        self._opened = True
        return rec

    # ------------------------------------------------------------------ life cycle
    def open(self, *, fresh: bool, reuse: bool = False) -> "RunFolder":
        """Acquire the lock and mark the run ``running``.

        Args:
            fresh: a new run. The folder must hold no other run's files, unless ``reuse``: then
                they are deleted first. ``False``: a resume/extension of the run already here
                (its previous finals are invalidated, see :meth:`begin_resume`).
            reuse: the user asked for this folder to be reused by a fresh run.
        """
        self.acquire()
        try:
            if fresh:
                self.open_fresh(reuse=reuse)
            else:
                self.begin_resume()
        except BaseException:
            self._abandon()
            raise
        return self

    def open_fresh(self, reuse: bool = False) -> list[str]:
        """A fresh run starts here: refuse an old run's files (or delete them with ``reuse``)."""
        self._require_lock()
        old = self._old_run_files()
        if old and not reuse:
            st = read_status(self.path)
            what = f"a {st.get('state', 'damaged')} run" if st is not None else "another run's files"
            raise ConfigError(f"{self.path} already holds {what} ({', '.join(old[:4])}"
                              f"{', ...' if len(old) > 4 else ''}); resume it or choose another "
                              f"folder")
        gone = self.clear_old_run()
        self.set_status("running")
        return gone

    def _abandon(self) -> None:
        """Release; a folder this run created and never started in is removed again."""
        try:
            if self._created and not self._opened:
                for name in (LOCK_FILE, STATUS_FILE):
                    try:
                        (self.path / name).unlink()
                    except FileNotFoundError:
                        pass
                try:
                    self.path.rmdir()
                except OSError:
                    pass
        finally:
            self.release()

    def _old_run_files(self) -> list[str]:
        names = set()
        for name in (STATUS_FILE, MANIFEST_FILE):
            if (self.path / name).exists():
                names.add(name)
        names.update(self._manifest_files())
        for pattern in self.outputs:
            names.update(str(p.relative_to(self.path)) for p in self.path.glob(pattern))
        return sorted(n for n in names if n != LOCK_FILE
                      and ((self.path / n).exists() or (self.path / n).is_symlink()))

    def _manifest_files(self) -> list[str]:
        p = self.path / MANIFEST_FILE
        try:
            files = json.loads(p.read_text()).get("files", {})
        except (OSError, ValueError, AttributeError):
            return []
        return [f for f in files if isinstance(f, str) and _inside(self.path, f)]

    def clear_old_run(self) -> list[str]:
        """Delete the files of the run that used this folder before (manifest, outputs, status)."""
        self._require_lock()
        gone = []
        for name in [n for n in self._old_run_files() if n not in (STATUS_FILE, MANIFEST_FILE)] + \
                [MANIFEST_FILE, STATUS_FILE]:
            p = self.path / name
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            elif p.exists() or p.is_symlink():
                p.unlink()
            else:
                continue
            gone.append(name)
        return gone

    def begin_resume(self, extra_finals: Iterable[str] = (), keep: Iterable[str] = ()) -> list[str]:
        """A resume or extension starts: mark ``running`` and remove the previous finals now.

        Args:
            extra_finals: final files to remove even if no manifest lists them (older runs).
            keep: manifest files that are the run's inputs or state (its config...), kept.
        """
        self._require_lock()
        self.set_status("running", resumed_at=_now())
        return self.invalidate_finals(extra_finals, keep=keep)

    def invalidate_finals(self, extra_finals: Iterable[str] = (), keep: Iterable[str] = ()) -> list[str]:
        """Remove the manifest and the final files it lists (and ``extra_finals``), but ``keep``."""
        self._require_lock()
        st = read_status(self.path) or {}
        if st.get("state") != "running":
            self.set_status("running", invalidated_at=_now())
        keep = set(keep)
        names = [f for f in self._manifest_files() + [f for f in extra_finals if _inside(self.path, f)]
                 if f not in keep]
        manifest = self.path / MANIFEST_FILE
        if manifest.exists():
            manifest.unlink()  # first: from here on no reader takes the old finals as a unit
        gone = []
        for name in dict.fromkeys(names):
            p = self.path / name
            if p.exists():
                p.unlink()
                gone.append(name)
        return gone

    def finish(self, files: Iterable[str], **extra: Any) -> dict:
        """Seal the run: ``manifest.json`` (size, sha256 of each final file), then ``finished``."""
        self._require_lock()
        self.check_present()
        entries = {}
        for name in files:
            p = self.path / name
            if not p.is_file():
                raise FileNotFoundError(f"final file {name} was not written in {self.path}")
            entries[str(name)] = {"bytes": p.stat().st_size, "sha256": sha256_file(p)}
        manifest = {"kind": self.kind, "written_at": _now(), "files": entries}
        write_json(self.path / MANIFEST_FILE, manifest)
        self.set_status("finished", **extra)
        return manifest

    def fail(self, exc: BaseException) -> bool:
        """Mark the run ``failed`` (``interrupted`` for Ctrl-C / SIGTERM) with the reason.

        Returns False when the status itself cannot be written (a full disk, the folder gone);
        then a note on ``exc`` says so, and the command's one error line carries it.
        """
        interrupted = isinstance(exc, (KeyboardInterrupt, Terminated))
        if isinstance(exc, OSError):
            msg = os_error_text(exc)
        else:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        try:
            self.set_status("interrupted" if interrupted else "failed", error=f"{type(exc).__name__}: {msg}")
        except OSError as err:
            if str(err) == str(exc):  # the same cause (the folder is gone): the line says it
                return False
            notes = getattr(exc, "__notes__", None)
            if not isinstance(notes, list):
                notes = []
                exc.__notes__ = notes  # what BaseException.add_note (Python 3.11) does
            notes.append(f"{self.path / STATUS_FILE} could not be marked "
                         f"{'interrupted' if interrupted else 'failed'} ({err.strerror or err})")
            return False
        return True

    def __enter__(self) -> "RunFolder":
        if not self.locked:
            raise RuntimeError("use `with RunFolder(...).open(fresh=...) as run:` (or acquire() first)")
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None or not self.locked:
            self.release()
            return
        if not self._opened:  # refused before it started: the folder is as it was
            self._abandon()
            return
        if isinstance(exc, OSError) and exc.filename is None:  # e.g. ENOSPC from a library's write
            exc.filename = str(self.path)
        try:
            st = read_status(self.path) or {}
            if st.get("state") != "finished":
                self.fail(exc)
        finally:
            self.release()


def check_run_kind(path: "str | Path", kind: str, flag: str = "--out") -> None:
    """Refuse a folder that holds another kind of csc run (e.g. ``simulate`` into an optimize run).

    Raises:
        ConfigError: ``path/status.json`` records a run of another kind (or is damaged).
    """
    st = read_status(path)
    if st is None:
        return
    other = st.get("kind")
    if other != kind:
        what = f"a csc {other} run" if other else "a run with a damaged status.json"
        raise ConfigError(f"{flag} {path}: the folder holds {what}, not {kind} results; "
                          f"choose another folder")


def open_results_folder(path: "str | Path", kind: str, outputs: Sequence[str], *,
                        flag: str = "--out") -> RunFolder:
    """Own ``path`` for a results command (simulate, compare, evaluate, report) and start it.

    The reuse policy of these commands: a new run into a folder holding results of the same
    kind *replaces* them (the old run's manifest files and every file matching ``outputs`` are
    deleted first, so nothing of the previous run stays beside the new results); a folder
    holding another kind of run is refused, and so is one a live run holds
    (:class:`RunLockedError`). Use it as ``with open_results_folder(...) as run: ...;
    run.finish(files)``.
    """
    run = RunFolder(path, kind=kind, outputs=outputs)
    run.acquire()
    try:
        check_run_kind(run.path, kind, flag)
        run.open_fresh(reuse=True)
    except BaseException:
        run._abandon()
        raise
    return run


def _inside(folder: Path, name: str) -> bool:
    try:
        return (folder / name).resolve().is_relative_to(folder.resolve()) and not Path(name).is_absolute()
    except (OSError, ValueError):
        return False


class FinishedRun:
    """A verified finished run: ``path``, ``status`` and ``files`` (the manifest's entries)."""

    def __init__(self, path: Path, status: dict, files: dict):
        self.path, self.status, self.files = path, status, files

    def file(self, name: str) -> Path:
        if name not in self.files:
            raise ConfigError(f"{self.path}: {name} is not one of the run's final files")
        return self.path / name


def open_finished_run(path: "str | Path", *, kind: Optional[str] = None, verify: bool = True,
                      needs: Sequence[str] = ()) -> FinishedRun:
    """Open a run folder for reading, refusing anything but a whole, finished run.

    Args:
        kind: the expected run kind (e.g. ``"optimize"``), checked when given.
        verify: check every manifest file's size and sha256.
        needs: files that must be among the finals.

    Raises:
        ConfigError: one line: not a run folder, still running (PID, start), killed, failed,
            interrupted, stale (a file changed or missing since the run finished), or missing a
            needed file.
    """
    p = Path(path)
    if not p.is_dir():
        raise ConfigError(f"{p}: no such run folder")
    st = read_status(p)
    if st is None:
        what = f"a finished csc {kind} run" if kind else "a finished csc run"
        raise ConfigError(f"{p}: not {what} (no {STATUS_FILE}: not a run folder, or one from "
                          f"before csc-env recorded run status)")
    state = st.get("state")
    holder = _holder(p)
    if state == "running" or (holder is not None and state != "finished"):
        if holder is not None:
            raise ConfigError(f"{p}: run still in progress ({_describe_holder(holder)})")
        raise ConfigError(f"{p}: the run was killed while running (started {st.get('started_at', '?')}, "
                          f"last update {st.get('updated_at', '?')}); resume it or start it again")
    if state in ("failed", "interrupted"):
        err = st.get("error")
        raise ConfigError(f"{p}: the run {state}" + (f" ({err})" if err else "") + "; its results are incomplete")
    if state != "finished":
        raise ConfigError(f"{p}: {STATUS_FILE} is damaged or has an unknown state {state!r}")
    if kind is not None and st.get("kind") != kind:
        raise ConfigError(f"{p}: a {st.get('kind')!r} run, not a {kind!r} run")
    try:
        files = json.loads((p / MANIFEST_FILE).read_text())["files"]
        if not isinstance(files, dict):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError):
        raise ConfigError(f"{p}: finished, but its {MANIFEST_FILE} is missing or damaged; "
                          f"the results cannot be trusted as a unit") from None
    for name in needs:
        if name not in files:
            raise ConfigError(f"{p}: {name} is not among the run's final files")
    if verify:
        for name, meta in files.items():
            f = p / name
            if not f.is_file():
                raise ConfigError(f"{p}: stale run: final file {name} is missing")
            if f.stat().st_size != meta.get("bytes") or sha256_file(f) != meta.get("sha256"):
                raise ConfigError(f"{p}: stale run: {name} changed after the run finished "
                                  f"(sha256 differs from {MANIFEST_FILE})")
    return FinishedRun(p, st, files)
