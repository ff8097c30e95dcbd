"""How the core compiles with numba: three decorators, and the first-use notice.

* :data:`kernel`: ``njit(cache=True)``, entry points and functions that allocate arrays.
* :data:`inline`: ``njit(cache=True, inline="always")``, the small functions kernels are
  written from; numba pastes their code into the caller before compiling it.
* :data:`nrt_free`: ``njit(cache=True, _nrt=False)``, the loops that call :data:`inline`
  helpers with arrays. Numba counts references to every array bound to a helper's argument
  (two atomic operations per array per call, which it cannot drop inside loops): an inlined
  per-cell distance helper taking nine arrays made the Voronoi kernel 9x slower. A function
  compiled without reference counting (it may not create arrays: the :data:`kernel` that
  calls it allocates them) runs its inlined helpers as fast as the code written out in place
  (measured; ``docs/core.md``).

``_nrt`` is a private numba option (numba declined to make it public). :func:`nrt_option_works`
checks once, on import, that this numba accepts it; if it does not (a numba that drops it, or
``CSC_ENV_NUMBA_NRT=1`` in the environment, which forces the fallback for tests), :data:`nrt_free`
is plain :data:`kernel`: the same code with reference counting, identical results, slower
Voronoi kernels. ``pyproject.toml`` bounds numba to the releases tested.

Compiled code is cached on disk (``cache=True``) where numba puts it: ``__pycache__`` beside
the sources when that folder is writable, else the user cache (``$XDG_CACHE_HOME/numba``,
normally ``~/.cache/numba``), or ``$NUMBA_CACHE_DIR`` when set. :func:`announce_compile`
prints one line on stderr before kernels are compiled (not when they load from the cache).
"""

from __future__ import annotations

import os
import sys
from typing import Iterable

from numba import njit

try:  # numba's own target options: where the private ``_nrt`` option is declared
    from numba.core.cpu import CPUTargetOptions
except ImportError:  # numba moved them: take the plain decorator
    CPUTargetOptions = None

__all__ = ["kernel", "inline", "nrt_free", "nrt_option_works", "NRT_FREE", "pending_compile",
           "announce_compile", "COMPILE_NOTICE"]

kernel = njit(cache=True)
inline = njit(cache=True, inline="always")


def nrt_option_works() -> bool:
    """Whether this numba takes the private ``_nrt=False`` option (checked against its target
    options, without compiling); ``CSC_ENV_NUMBA_NRT=1`` answers no, to test the fallback."""
    if os.environ.get("CSC_ENV_NUMBA_NRT") == "1":
        return False
    return CPUTargetOptions is not None and hasattr(CPUTargetOptions, "_nrt")


#: whether :data:`nrt_free` compiles without reference counting in this process
NRT_FREE = nrt_option_works()
nrt_free = njit(cache=True, _nrt=False) if NRT_FREE else kernel

COMPILE_NOTICE = "csc-env: compiling numba kernels (first use, cached afterwards)"

_checked: set[int] = set()  # dispatchers known to be compiled or cached in this process


def _cached_on_disk(dispatcher) -> bool:
    """Whether the on-disk cache holds code of ``dispatcher`` for this machine (any signature)."""
    try:
        cache_file = dispatcher._cache._cache_file
        magic = dispatcher.targetctx.codegen().magic_tuple()
        return any(key[1] == magic for key in cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba internals moved: assume cached, stay quiet
        return True


def pending_compile(dispatchers: Iterable) -> list[str]:
    """Names of the kernels among ``dispatchers`` that a call would compile (neither compiled
    in this process nor in the disk cache)."""
    out = []
    for d in dispatchers:
        if id(d) in _checked:
            continue
        if d.overloads or _cached_on_disk(d):
            _checked.add(id(d))
        else:
            out.append(d.py_func.__name__)
    return out


def announce_compile(dispatchers: Iterable) -> bool:
    """Print :data:`COMPILE_NOTICE` (and the kernels' names) on stderr if calling
    ``dispatchers`` will compile any of them; each kernel is announced once per process.
    Returns whether it printed."""
    dispatchers = list(dispatchers)
    names = pending_compile(dispatchers)
    if not names:
        return False
    # on a terminal a progress bar may be drawing on the current line: start a new one
    lead = "\n" if getattr(sys.stderr, "isatty", lambda: False)() else ""
    print(f"{lead}{COMPILE_NOTICE}: {', '.join(names)} ...", file=sys.stderr, flush=True)
    _checked.update(id(d) for d in dispatchers)
    return True
