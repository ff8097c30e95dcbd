"""How the core compiles with numba: three decorators.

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
"""

from __future__ import annotations

from numba import njit

__all__ = ["kernel", "inline", "nrt_free"]

kernel = njit(cache=True)
inline = njit(cache=True, inline="always")
nrt_free = njit(cache=True, _nrt=False)
