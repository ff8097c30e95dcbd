"""The compiled unicycle (sec. 2, eq. 10): twin of :func:`csc_env.core.models.unicycle_step`."""

from __future__ import annotations

import math

from csc_env.core._jit import inline, kernel

__all__ = ["unicycle_step"]


@inline
def _clip(u, u_max):
    """Eq. 10's turn-rate saturation ``clip(u, -u_max, u_max)``."""
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u


@inline
def _advance(x, y, psi, step):
    """``(x, y) + v dt (cos psi, sin psi)``, with ``step = v dt``."""
    return x + step * math.cos(psi), y + step * math.sin(psi)


@inline
def _mirror(x, y, psi, width, height):
    """``(psi', out)``: ``psi`` mirrored off every wall that ``(x, y)`` lies beyond
    (``pi - psi`` for a side wall, ``-psi`` for the bottom or top), and whether it did."""
    out_x = x < 0.0 or x > width
    out_y = y < 0.0 or y > height
    if out_x:
        psi = math.pi - psi
    if out_y:
        psi = -psi
    return psi, out_x or out_y


@kernel
def unicycle_step(pos, heading, speed, turn_rate, dt, turn_rate_max, width, height, reflect,
                  new_pos, new_heading, reflected):
    """Compiled :func:`csc_env.core.models.unicycle_step` (sec. 2, eq. 10), into outputs.

    ``psi += clip(u) dt``; ``x += v cos(psi) dt``, ``y += v sin(psi) dt``; with ``reflect`` a
    UAV whose next position would leave ``[0, W] x [0, H]`` has its heading mirrored off that
    wall (``pi - psi`` side, ``-psi`` bottom/top) and moves with it. Headings wrapped to
    ``[-pi, pi)``. Returns the number of non-finite turn rates (the outputs are then invalid).
    """
    step = speed * dt
    two_pi = 2.0 * math.pi
    bad = 0
    for b in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            u = turn_rate[b, i]
            if not math.isfinite(u):
                bad += 1
            psi = heading[b, i] + _clip(u, turn_rate_max) * dt
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            nxp, nyp = _advance(x, y, psi, step)
            hit = False
            if reflect:
                psi, hit = _mirror(nxp, nyp, psi, width, height)
                if hit:
                    nxp, nyp = _advance(x, y, psi, step)
                    # a UAV on one wall flying along it can be put a hair outside it by the
                    # rounding of the mirrored heading: mirror off that wall too
                    psi, again = _mirror(nxp, nyp, psi, width, height)
                    if again:
                        nxp, nyp = _advance(x, y, psi, step)
            new_pos[b, i, 0] = nxp
            new_pos[b, i, 1] = nyp
            new_heading[b, i] = (psi + math.pi) % two_pi - math.pi
            reflected[b, i] = hit
    return bad
