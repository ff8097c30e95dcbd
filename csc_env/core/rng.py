"""The counter-based generator behind every sensor observation (eq. 4's ``Z``).

The uniform for agent ``i`` looking at cell ``(iy, ix)`` at step ``k`` is a fixed hash of
``(key, k, i, iy * nx + ix)``, with ``key`` derived from the sensor seed through
``numpy.random.SeedSequence`` (:func:`csc_env.core.simulation.sensor_key`):

    u = (mix(mix(mix(key ^ k) ^ i) ^ cell) >> 11) * 2^-53

A mission's observations therefore do not depend on how many copies run beside it, in which
order agents are processed, or which process runs it. Twin: ``tests/reference.py`` (Python
integers masked to 64 bits).
"""

from __future__ import annotations

import numpy as np

from csc_env.core._jit import inline

__all__ = ["mix64", "uniform01", "agent_stream", "cell_uniform"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2^-53


@inline
def mix64(z):
    """SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mixer."""
    z = (z + _GOLDEN)
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@inline
def uniform01(key, step, agent, cell):
    """Uniform in [0, 1) for (key, step, agent, cell): three chained SplitMix64 rounds.

    ``u = (mix(mix(mix(key ^ step) ^ agent) ^ cell) >> 11) * 2^-53``; the first two rounds
    depend on ``(key, step, agent)`` only, so the kernels hoist them out of the cell loop
    (:func:`agent_stream` then :func:`cell_uniform`), with the same result.
    """
    return cell_uniform(agent_stream(key, step, agent), cell)


@inline
def agent_stream(key, step, agent):
    """The first two rounds of :func:`uniform01`: the per-(step, agent) stream state."""
    h = mix64(key ^ np.uint64(step))
    return mix64(h ^ np.uint64(agent))


@inline
def cell_uniform(h, cell):
    """The last round of :func:`uniform01` for one cell of a stream ``h``."""
    return float(mix64(h ^ np.uint64(cell)) >> _S11) * _INV53
