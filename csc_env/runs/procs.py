"""Worker processes die with their parent; no temp files, hung connections or oversized pools.

* :func:`die_with_parent` / :func:`pool_initializer`: a multiprocessing pool initializer that
  makes a worker die within about a second of its parent dying by *any* signal (``kill -9``
  included): Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes where available, plus a
  daemon watchdog thread polling ``os.getppid()`` (portable; it also covers a parent thread that
  is not the one that started the worker, which is what ``PDEATHSIG`` is tied to).
  The resource tracker of a ``spawn`` pool exits by itself once every process holding its pipe
  (the parent and the workers) is gone, so it does not linger either.
* :func:`sigterm_raises`: inside it, SIGTERM raises :class:`Terminated` in the main thread, so
  ``finally`` blocks run (pools shut down, temporaries removed, the run marked interrupted)
  as they do for Ctrl-C.
* :func:`signals_held`: inside it, Ctrl-C and SIGTERM wait until the block ends, so a write that
  a third-party library cannot undo halfway (torch's zip writer raises from its own cleanup
  when an exception cuts it) finishes first.
* :func:`clean_stale_temporaries`: removes ``.<name>.<random>.tmp`` files left by
  :func:`csc_env.runs.files.atomic_write` in a process killed by ``kill -9``; call it once the folder is
  owned (:class:`csc_env.runs.folders.RunFolder` does).
* :func:`connect_ray`: ``ray.init(address=...)`` with a reachability check and a timeout, and a
  one-line :class:`~csc_env.config.ConfigError` instead of a hang.
* :func:`start_local_ray`: a Ray instance of this process's own, on loopback only (node address
  127.0.0.1, no port outside it).
* :func:`warning_lines`: a ``warnings.showwarning`` that prints ``csc <command>: warning: <message>``
  once; :func:`pool_initializer` installs it in pool workers of a ``csc`` command.
* :func:`cap_workers`: ``--workers`` capped at the number of tasks and of usable CPUs, with a note.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
import tempfile
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Optional

from csc_env.config import ConfigError

__all__ = ["Terminated", "die_with_parent", "pool_initializer", "sigterm_raises", "signals_held",
           "clean_stale_temporaries", "connect_ray", "start_local_ray", "loopback_ray_env",
           "cap_workers", "usable_cpus", "held_stderr", "warning_lines", "LOOPBACK_RAY_ENV",
           "COMMAND_ENV"]

#: Set by the ``csc`` command while it runs (its sub-command's name), inherited by pool workers.
COMMAND_ENV = "CSC_COMMAND"

#: With this environment, Ray keeps every address of a local instance on 127.0.0.1 (node IP,
#: GCS, raylet, object manager, workers): without it Ray swaps 127.0.0.1 for the machine's
#: interface address and listens on 0.0.0.0. It also makes Ray refuse a second node joining
#: (``ray start --address``), which a local instance never has.
LOOPBACK_RAY_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}

PR_SET_PDEATHSIG = 1
WATCHDOG_PERIOD_S = 0.5


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (raised by :func:`sigterm_raises`); handled wherever Ctrl-C is."""


def _set_pdeathsig(sig: int = signal.SIGKILL) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        # the process's own symbols hold libc's prctl; ctypes.util.find_library("c") would run
        # `ldconfig -p` in a child process, one more process per worker at every pool start
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watchdog(parent_pid: int, period_s: float) -> None:
    while True:
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(period_s)


def die_with_parent(parent_pid: Optional[int] = None, period_s: float = WATCHDOG_PERIOD_S) -> None:
    """Make this (worker) process die when ``parent_pid`` (default: the current parent) dies."""
    parent_pid = os.getppid() if parent_pid is None else int(parent_pid)
    _set_pdeathsig(signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=_watchdog, args=(parent_pid, period_s), name="csc-parent-watchdog",
                     daemon=True).start()


def pool_initializer(parent_pid: int, inner: Optional[Callable[..., Any]] = None, inner_args: tuple = ()) -> None:
    """Pool ``initializer``: :func:`die_with_parent`, then ``inner(*inner_args)``.

    Use as ``ProcessPoolExecutor(initializer=pool_initializer, initargs=(os.getpid(), init, args))``.
    """
    die_with_parent(parent_pid)
    command = os.environ.get(COMMAND_ENV)
    if command:  # a worker of a csc command: its warnings are lines of that command
        warnings.showwarning = warning_lines(command)
    if inner is not None:
        inner(*inner_args)


def warning_lines(command: str, stream=None) -> Callable[..., None]:
    """A ``warnings.showwarning``: ``csc <command>: warning: <message>`` on ``stream`` (stderr),
    each message once; a warning raised in another package's code names it."""
    seen: set = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = "; ".join(ln.strip() for ln in str(message).splitlines() if ln.strip())
        mod = _package_of(filename)
        origin = "" if mod in ("csc_env", "csc_baselines", "csc_train", "") else \
            f" ({category.__name__} from {mod})"
        if (category, text) in seen:
            return
        seen.add((category, text))
        write_line(f"csc {command}: warning: {text}{origin}", stream or sys.stderr)

    return show


def write_line(text: str, stream) -> None:
    """Write ``text`` and its newline to ``stream`` in one ``os.write`` where the stream has a file
    descriptor, so that lines of processes sharing a pipe (pool workers on one stderr) never
    interleave; ``print`` writes the text and the newline separately."""
    data = text + "\n"
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):  # an in-memory stream (io.StringIO, pytest's capsys)
        stream.write(data)
        stream.flush()
        return
    stream.flush()  # whatever the stream holds goes first
    os.write(fd, data.encode(getattr(stream, "encoding", None) or "utf-8", "replace"))


def _package_of(filename: str) -> str:
    """The top-level package a warning's source file belongs to (``""`` if unknown)."""
    try:
        path = Path(filename).resolve()
    except (OSError, ValueError, TypeError):
        return ""
    for mod in list(sys.modules.values()):
        f = getattr(mod, "__file__", None)
        name = getattr(mod, "__name__", "")
        if f and "." not in name and Path(f).name == "__init__.py":
            try:
                if path.is_relative_to(Path(f).resolve().parent):
                    return name
            except (OSError, ValueError):
                continue
    return ""


@contextmanager
def sigterm_raises():
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (no-op elsewhere)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise Terminated(f"terminated by signal {signum}")

    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextmanager
def signals_held():
    """Within the block, SIGINT and SIGTERM are held; the first that arrived is handled, as it
    would have been, when the block ends (main thread; a no-op elsewhere). For short writes only:
    a second Ctrl-C does not cut the block either."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, lambda signum, frame: arrived.append(signum)) for s in sigs}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if arrived:
            handler = old[arrived[0]]
            if callable(handler):
                handler(arrived[0], None)  # raises KeyboardInterrupt / Terminated
            elif handler == signal.SIG_DFL:
                signal.raise_signal(arrived[0])


def clean_stale_temporaries(folder: "str | Path", subfolders: "tuple[str, ...]" = ()) -> list[Path]:
    """Remove ``.<name>.<random>.tmp`` files (:func:`csc_env.runs.files.atomic_write`) in ``folder`` and
    in the named ``subfolders`` of it (e.g. ``checkpoints`` of a training run); never deeper.

    Only call this while owning the folder: a live writer's temporary looks the same.
    """
    gone = []
    root = Path(folder)
    for d in (root, *(root / s for s in subfolders)):
        if not d.is_dir() or d.is_symlink() and d != root:
            continue
        for p in d.glob(".*.tmp"):
            try:
                if p.is_file() and not p.is_symlink():
                    p.unlink()
                    gone.append(p)
            except OSError:
                pass
    return gone


def usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def cap_workers(requested: int, n_tasks: Optional[int] = None, *, flag: str = "--workers",
                note: Callable[[str], None] = lambda s: print(s, file=sys.stderr)) -> int:
    """``requested`` capped at ``n_tasks`` and the usable CPUs; a note says when it was capped.

    Raises:
        ConfigError: ``requested`` is not an integer >= 1.
    """
    if isinstance(requested, bool) or not isinstance(requested, int) or requested < 1:
        raise ConfigError(f"{flag} must be an integer >= 1, got {requested!r}")
    cpus = usable_cpus()
    limit = cpus if n_tasks is None else max(1, min(cpus, int(n_tasks)))
    if requested > limit:
        why = (f"{n_tasks} task(s)" if n_tasks is not None and int(n_tasks) < cpus
               else f"{cpus} usable CPU(s)")
        note(f"note: {flag} {requested} capped at {limit} ({why})")
        return limit
    return requested


def _host_port(address: str) -> Optional[tuple[str, int]]:
    a = address
    for prefix in ("ray://", "http://", "https://"):
        if a.startswith(prefix):
            a = a[len(prefix):]
    a = a.rstrip("/")
    host, sep, port = a.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def connect_ray(address: Optional[str], timeout_s: float = 30.0, **init_kwargs: Any):
    """``ray.init`` with a timeout: join ``address`` (or start a local instance if ``None``).

    ``host:port`` / ``ray://host:port`` addresses are first probed with a TCP connection of
    ``timeout_s`` (an unreachable cluster used to hang past two minutes inside ``ray.init``);
    Ray's own GCS connection timeout is set to the same budget.

    Raises:
        ConfigError: ray not installed, address malformed, unreachable, or not answering in time.
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs ray: pip install 'csc-env[ray]'") from None
    if address:
        hp = _host_port(address)
        if hp is None and address != "auto":
            raise ConfigError(f"--address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
        if hp is not None:
            try:
                socket.create_connection(hp, timeout=timeout_s).close()
            except OSError as exc:
                raise ConfigError(f"--address {address}: Ray cluster unreachable within {timeout_s:g} s "
                                  f"({exc.strerror or exc})") from None
        init_kwargs = {"address": address, **init_kwargs}
    # ray's own wait for the GCS (default 60 s and retries) gets the same budget
    os.environ.setdefault("RAY_gcs_rpc_server_connect_timeout_s", str(max(1, int(timeout_s))))
    init_kwargs.setdefault("logging_level", "warning")  # no "Connecting to ..." lines on stderr
    try:
        with held_stderr():  # Ray's C++ client logs a refused token itself: one line is ours
            return ray.init(**init_kwargs)
    except Exception as exc:  # noqa: BLE001 - ray raises ConnectionError, RuntimeError, ...
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ConfigError(f"--address {address or 'local'}: cannot connect to Ray: {first}") from None


@contextmanager
def held_stderr():
    """Hold what is written to file descriptor 2 in the block (C++ libraries write there
    directly); pass it on if the block succeeds, drop it if the block raises (the error's one
    line says what went wrong)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield
        return
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                data = held.read()
                if data:
                    os.write(2, data)


@contextmanager
def loopback_ray_env():
    """Within the block, :data:`LOOPBACK_RAY_ENV` is set (the processes Ray spawns inherit it),
    and so is the constant an already imported Ray read from it at import time
    (``ray._private.ray_constants.ENABLE_RAY_CLUSTER``)."""
    old = {k: os.environ.get(k) for k in LOOPBACK_RAY_ENV}
    os.environ.update(LOOPBACK_RAY_ENV)
    consts = sys.modules.get("ray._private.ray_constants")
    old_const = getattr(consts, "ENABLE_RAY_CLUSTER", None)
    if old_const is not None:
        consts.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if old_const is not None:
            consts.ENABLE_RAY_CLUSTER = old_const
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def start_local_ray(num_cpus: int, *, temp_dir: "str | Path | None" = None, **init_kwargs: Any):
    """Start this process's own Ray instance, bound to 127.0.0.1 only.

    Every Ray instance the project starts for itself (``csc optimize --executor ray`` and
    ``csc train --algo rllib-ppo`` without ``--address``) comes from here: node address
    127.0.0.1, every port it opens listens on loopback (:data:`LOOPBACK_RAY_ENV`), no dashboard.
    A cluster meant for several machines is started apart (``ray start``, docs/optimize.md) and
    joined with ``--address``.

    Raises:
        ConfigError: ray not installed, or Ray fails to start (its first line).
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("a local Ray needs ray: pip install 'csc-env[ray]'") from None
    kw = {"num_cpus": int(num_cpus), "include_dashboard": False, "log_to_driver": False,
          "_node_ip_address": "127.0.0.1", "logging_level": "warning", **init_kwargs}
    if temp_dir is not None:
        kw["_temp_dir"] = str(Path(temp_dir).resolve())
    with loopback_ray_env():
        try:
            return ray.init(**kw)
        except Exception as exc:  # noqa: BLE001 - ray raises RuntimeError, ConnectionError, ...
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise ConfigError(f"cannot start a local Ray: {first}") from None
