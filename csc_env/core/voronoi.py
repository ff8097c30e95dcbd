"""Voronoi partition of each team's sub-area and its masses and centroids (eqs. 7-9).

Each team's cells go to the team's nearest agent, ties to the lower agent index (eq. 7);
agent ``j`` accumulates ``phi`` of its own map over its cell: ``A_j = sum phi delta`` (eq. 8)
and ``C_j = (1/A_j) sum mu_c phi delta`` (eq. 9).

Brute force (:func:`voronoi_moments_bruteforce`, the twin) costs cells x agents distances.
The fast kernels work row by row: along a grid row ``y_c``,

    ||mu_c - mu_j||^2 = x^2 + ( -2 x_j x + x_j^2 + (y_c - y_j)^2 ),

so the nearest agent as a function of ``x`` is the lower envelope of one line per agent
(:func:`_lower_envelope`, the convex-hull trick over agents sorted by ``x_j``), and each agent
owns one contiguous run of the row (:func:`_walk_envelope`). Every breakpoint is placed with
the exact float distances the brute force computes, so the owners are bit-identical to it;
the runs are then summed without any distance test. See ``docs/core.md``.

Arrays carry the batch axis first: ``pos (B, N, 2)``, ``phi (B, M, ny, nx)``.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from csc_env.core._jit import inline, kernel, nrt_free

__all__ = ["voronoi_moments", "voronoi_mass_centroid", "voronoi_owner",
           "voronoi_moments_bruteforce"]

_EPS = 2.220446049250313e-16

#: A team's members sorted by ``x`` (``agent``, ``x``, ``y``), in groups ``[start, end)`` of
#: near-equal ``x``.
Team = namedtuple("Team", "agent x y start end")
#: The row's lower envelope: per line, the group's ``X = x_g``, ``C = X^2 + e``, ``e`` its least
#: ``(y_c - y_j)^2``, ``best`` that member, ``exact`` (resolve cell by cell), the group
#: ``[start, end)`` in :class:`Team`, and ``cross`` the estimated breakpoint with the next line.
Hull = namedtuple("Hull", "X C e best exact start end cross")
#: Runs ``[start, end)`` of one ``owner`` along a row.
Runs = namedtuple("Runs", "start end owner")


@kernel
def voronoi_moments_bruteforce(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                               mass, sum_x, sum_y):
    """Voronoi masses and first moments (eqs. 8-9) by brute force: every cell x every agent.

    Same arguments and outputs as :func:`voronoi_moments`; kept as its slow twin (benchmarks
    and tests). Summation order per agent is row-major, so the two agree to rounding.
    """
    mass[:] = 0.0
    sum_x[:] = 0.0
    sum_y[:] = 0.0
    for b in range(pos.shape[0]):
        for t in range(rects.shape[0]):
            for iy in range(rects[t, 2], rects[t, 3]):
                yc = (iy + 0.5) * dy
                for ix in range(rects[t, 0], rects[t, 1]):
                    xc = (ix + 0.5) * dx
                    best = -1
                    bd = np.inf
                    for m in range(n_members[t]):
                        j = members[t, m]
                        ex = xc - pos[b, j, 0]
                        ey = yc - pos[b, j, 1]
                        d = ex * ex + ey * ey
                        if d < bd:
                            bd = d
                            best = j
                    w = phi[b, map_of_agent[best], iy, ix]
                    mass[b, best] += w
                    sum_x[b, best] += w * xc
                    sum_y[b, best] += w * yc


# ----------------------------------------------------------------------------- one team
@kernel
def _stable_order_by_x(pos, b, members, nm):
    """Positions ``m`` of ``members[:nm]`` in ascending ``x``, ties in index order (insertion
    sort: teams are small, and numba's own argsort costs seconds to compile)."""
    order = np.empty(nm, dtype=np.int64)
    for m in range(nm):
        x = pos[b, members[m], 0]
        k = m
        while k > 0 and pos[b, members[order[k - 1]], 0] > x:
            order[k] = order[k - 1]
            k -= 1
        order[k] = m
    return order


@kernel
def _team_sorted(pos, b, members, nm, tol):
    """The team's :class:`Team`, sorted by x (stable: ties by index), grouped where
    consecutive x differ by at most ``tol`` (near-parallel lines, whose breakpoints rounding
    would blur), and the number of groups."""
    order = _stable_order_by_x(pos, b, members, nm)
    srt = np.empty(nm, dtype=np.int64)
    sx = np.empty(nm)
    sy = np.empty(nm)
    for m in range(nm):
        j = members[order[m]]
        srt[m] = j
        sx[m] = pos[b, j, 0]
        sy[m] = pos[b, j, 1]
    gs = np.empty(nm, dtype=np.int64)
    ge = np.empty(nm, dtype=np.int64)
    ng = 0
    for m in range(nm):
        if m == 0 or sx[m] - sx[m - 1] > tol:
            gs[ng] = m
            ng += 1
        ge[ng - 1] = m + 1
    return Team(srt, sx, sy, gs, ge), ng


@inline
def _row_bound(pos, b, yc, dx, runs, n):
    """Bound on every cell's nearest squared distance in row ``y_c``: the previous row's
    owner of the cell's run is at most this far (``d`` is convex in ``x`` along a run); an
    agent with ``(y_c - y_j)^2`` above it is strictly farther than the nearest at every cell,
    so it cannot own or tie (the margin covers rounding). ``inf`` on a team's first row."""
    if n == 0:
        return np.inf
    dmax = 0.0
    for r in range(n):
        j = runs.owner[r]
        ey = yc - pos[b, j, 1]
        ea = (runs.start[r] + 0.5) * dx - pos[b, j, 0]
        eb = (runs.end[r] - 0.5) * dx - pos[b, j, 0]
        dmax = max(dmax, max(ea * ea, eb * eb) + ey * ey)
    return dmax * (1.0 + 1e-9) + 1e-9


# ----------------------------------------------------------------------------- the envelope
@inline
def _group_best(a0, a1, team, e_row, xlo, xhi):
    """``(k, e, exact)`` of group ``[a0, a1)``: the member with the least ``e = (y_c -
    y_j)^2`` (lower index on ties), and whether another member's ``e`` is within what the
    group's ``x`` spread and rounding can make up, so that the owner may change along the row
    and must be resolved cell by cell with the exact distances."""
    kb = a0
    e1 = e_row[a0]
    if a1 - a0 == 1:
        return kb, e1, False
    for k in range(a0 + 1, a1):
        e = e_row[k]
        if e < e1 or (e == e1 and team.agent[k] < team.agent[kb]):
            e1 = e
            kb = k
    span = team.x[a1 - 1] - team.x[a0]
    L = max(abs(xlo - team.x[kb]), abs(xhi - team.x[kb])) + span
    lim = 2.0 * span * (L + span)
    for k in range(a0, a1):
        if k != kb and e_row[k] - e1 - lim <= 8.0 * _EPS * (L * L + e_row[k]):
            return kb, e1, True
    return kb, e1, False


@inline
def _lower_envelope(team, ng, e_row, dmax, xlo, xhi, half_inv_dx, hull):
    """The row's lower envelope of the lines ``-2 X x + X^2 + e`` (one per group, groups
    farther than ``dmax`` skipped) into ``hull``, by the convex-hull trick; returns the
    number of lines. A line touching the envelope at one point stays (it may own a tie)."""
    nh = 0
    for g in range(ng):
        kb, e1, exact = _group_best(team.start[g], team.end[g], team, e_row, xlo, xhi)
        if e1 > dmax:
            continue
        X = team.x[kb]
        C = X * X + e1
        # drop the last line while its interval [x_ab, x_bc] is empty
        while nh >= 2 and (C - hull.C[nh - 1]) * (hull.X[nh - 1] - hull.X[nh - 2]) < \
                (hull.C[nh - 1] - hull.C[nh - 2]) * (X - hull.X[nh - 1]):
            nh -= 1
        hull.X[nh] = X
        hull.C[nh] = C
        hull.e[nh] = e1
        hull.best[nh] = team.agent[kb]
        hull.exact[nh] = exact
        hull.start[nh] = team.start[g]
        hull.end[nh] = team.end[g]
        nh += 1
    # breakpoint estimates (cell units) all at once: independent divisions pipeline
    for k in range(nh - 1):
        hull.cross[k] = (hull.C[k + 1] - hull.C[k]) / (hull.X[k + 1] - hull.X[k]) \
            * half_inv_dx - 0.5
    return nh


@nrt_free
def _members_nearest(k0, k1, xc, team, e_row):
    """``(d, agent)``: exact float distance from the cell centre ``(xc, y_c)`` to the nearest
    of the sorted members ``[k0, k1)``, and that member (lower index on ties), as the brute
    force computes them."""
    dmin = np.inf
    owner = -1
    for k in range(k0, k1):
        ex = xc - team.x[k]
        d = ex * ex + e_row[k]
        if d < dmin or (d == dmin and team.agent[k] < owner):
            dmin = d
            owner = team.agent[k]
    return dmin, owner


@inline
def _distance(p, xc, hull, team, e_row):
    """``(d, agent)`` of line ``p`` at ``x = xc``: ``(xc - X_p)^2 + e_p`` and its owner, as
    the brute force computes them (exact groups member by member)."""
    if hull.exact[p]:
        return _members_nearest(hull.start[p], hull.end[p], xc, team, e_row)
    ex = xc - hull.X[p]
    return ex * ex + hull.e[p], hull.best[p]


@inline
def _breakpoint(p, cur, ix1, dx, hull, team, e_row):
    """``(s, lo_p, lo_q, hi_p, hi_q)``: the first cell ``s`` in ``[cur, ix1]`` from which line
    ``p + 1`` is strictly nearer than line ``p``, found from the estimate ``hull.cross[p]`` and
    settled with the exact distances, and the two lines' distances at cells ``s - 1`` (``lo``)
    and ``s`` (``hi``) where the search computed them, NaN where it did not. (An exact tie at
    ``s - 1`` is a near tie there: :func:`_near_tie` settles it.)"""
    fs = hull.cross[p]
    if fs < cur - 1.0:
        s = cur
    elif fs > ix1:
        s = ix1
    else:
        s = min(max(int(math.floor(fs)) + 1, cur), ix1)
    tie = False
    lo_p = lo_q = hi_p = hi_q = np.nan
    while s > cur:
        xc = (s - 0.5) * dx
        dp = _distance(p, xc, hull, team, e_row)[0]
        dq = _distance(p + 1, xc, hull, team, e_row)[0]
        if dq < dp:
            s -= 1
            hi_p, hi_q = dp, dq
        else:
            tie = dq == dp
            lo_p, lo_q = dp, dq
            break
    if s == cur or not tie:
        while s < ix1:
            xc = (s + 0.5) * dx
            dp = _distance(p, xc, hull, team, e_row)[0]
            dq = _distance(p + 1, xc, hull, team, e_row)[0]
            if dq < dp:
                hi_p, hi_q = dp, dq
                break
            tie = dq == dp
            lo_p, lo_q = dp, dq
            s += 1
    return s, lo_p, lo_q, hi_p, hi_q


@inline
def _near_tie(p, xc, dp, dq, tau0, tau1, hull, team, e_row):
    """Whether lines ``p`` and ``p + 1``, at distances ``dp``, ``dq`` from ``(xc, y_c)`` (NaN:
    computed here), are within ``tau0 + tau1 (dp + dq)`` (:func:`_tie_margin`) of each other
    there, so that a line the hull dropped may be nearer than both: the cell must then be
    settled over the whole team. Exact ties are near ties."""
    if dp != dp:
        dp = _distance(p, xc, hull, team, e_row)[0]
        dq = _distance(p + 1, xc, hull, team, e_row)[0]
    return abs(dp - dq) <= tau0 + tau1 * (dp + dq)


@inline
def _tie_margin(team, xlo, xhi, tol):
    """``(tau0, tau1)`` of :func:`_near_tie` for one team's domain ``[xlo, xhi]``.

    The hull's drop test (:func:`_lower_envelope`) works on rounded ``C = X^2 + e``: a line
    it drops may lie below the true envelope by ``delta ~ 8 eps (X^2 + d)``, and only near
    the crossing of its neighbours ``p``, ``p + 1``. Its slope differs from theirs by more
    than ``2 tol`` (the grouping), so it can be nearest only within ``delta / (2 tol)`` of
    that crossing, where ``|d_p - d_{p+1}| <= delta (1 + |X_{p+1} - X_p| / tol)``. The margin
    is that bound with a factor 2 to spare, the ``X`` and the cell's ``x`` at their largest
    over the team and domain."""
    nm = team.x.shape[0]
    lo = team.x[0]
    hi = team.x[nm - 1]
    big = max(lo * lo, hi * hi)
    f = 16.0 * _EPS * (1.0 + (hi - lo) / tol)
    return f * (2.0 * big + max(xlo * xlo, xhi * xhi)), f


@inline
def _cell_owner(p, nh, xc, hull, team, e_row):
    """Owner of the cell at ``xc`` on line ``p``'s stretch: the lowest agent index among
    line ``p`` and the following lines exactly as near."""
    d, o = _distance(p, xc, hull, team, e_row)
    for r in range(p + 1, nh):
        dr, o2 = _distance(r, xc, hull, team, e_row)
        if dr != d:
            break
        o = min(o, o2)
    return o


@inline
def _append_run(runs, n, start, end, owner):
    """Cells ``[start, end)`` to ``owner``: extends the last run if it is the same owner's and
    ends at ``start``; returns the number of runs."""
    if n > 0 and runs.owner[n - 1] == owner and runs.end[n - 1] == start:
        runs.end[n - 1] = end
        return n
    runs.start[n] = start
    runs.end[n] = end
    runs.owner[n] = owner
    return n + 1


@inline
def _walk_envelope(nh, ix0, ix1, dx, tau0, tau1, hull, team, e_row, runs):
    """The row ``[ix0, ix1)`` as runs of one owner, line after line of the envelope; cells
    of an exact group are settled cell by cell. The two cells about a breakpoint where the two
    lines are within rounding (:func:`_near_tie`, exact ties included) are settled over the
    whole team, because the hull may have dropped a third line that rounding makes nearer
    there. Returns the run count."""
    n = 0
    cur = ix0
    p = 0
    nm = team.x.shape[0]
    while True:
        near_lo = near_hi = False
        if p + 1 < nh:
            s, lo_p, lo_q, hi_p, hi_q = _breakpoint(p, cur, ix1, dx, hull, team, e_row)
            near_lo = s > cur and _near_tie(p, (s - 0.5) * dx, lo_p, lo_q, tau0, tau1, hull,
                                            team, e_row)
            near_hi = s < ix1 and _near_tie(p, (s + 0.5) * dx, hi_p, hi_q, tau0, tau1, hull,
                                            team, e_row)
        else:
            s = ix1
        if s > cur:
            last = s - 1 if near_lo else s  # cells [last, s) settled over the whole team
            c = cur if hull.exact[p] else last
            if c > cur:
                n = _append_run(runs, n, cur, c, hull.best[p])
            for cell in range(c, last):
                o = _cell_owner(p, nh, (cell + 0.5) * dx, hull, team, e_row)
                n = _append_run(runs, n, cell, cell + 1, o)
            if near_lo:
                o = _members_nearest(0, nm, (last + 0.5) * dx, team, e_row)[1]
                n = _append_run(runs, n, last, s, o)
            cur = s
        if near_hi:  # the first cell of line p + 1's stretch
            o = _members_nearest(0, nm, (s + 0.5) * dx, team, e_row)[1]
            n = _append_run(runs, n, s, s + 1, o)
            cur = s + 1
        if cur >= ix1 or p + 1 >= nh:
            return n
        p += 1


# ----------------------------------------------------------------------------- the sums
@inline
def _run_sums(phi, b, m, iy, start, end, dx):
    """``(sum phi, sum phi x_c)`` over cells ``[start, end)`` of row ``iy`` of map ``m``, in
    four independent chains (deterministic order)."""
    w0 = w1 = w2 = w3 = 0.0
    x0 = x1 = x2 = x3 = 0.0
    ix = start
    while ix + 4 <= end:
        v0 = phi[b, m, iy, ix]
        v1 = phi[b, m, iy, ix + 1]
        v2 = phi[b, m, iy, ix + 2]
        v3 = phi[b, m, iy, ix + 3]
        w0 += v0
        w1 += v1
        w2 += v2
        w3 += v3
        x0 += v0 * ((ix + 0.5) * dx)
        x1 += v1 * ((ix + 1.5) * dx)
        x2 += v2 * ((ix + 2.5) * dx)
        x3 += v3 * ((ix + 3.5) * dx)
        ix += 4
    while ix < end:
        v0 = phi[b, m, iy, ix]
        w0 += v0
        x0 += v0 * ((ix + 0.5) * dx)
        ix += 1
    return (w0 + w1) + (w2 + w3), (x0 + x1) + (x2 + x3)


@nrt_free
def _team_pass(pos, phi, map_of_agent, b, ix0, ix1, iy0, iy1, dx, dy, tol, team, ng, e_row,
               hull, runs, mass, sum_x, sum_y, owner):
    """One team of copy ``b`` over its domain ``[ix0, ix1) x [iy0, iy1)``: per row, the
    envelope's runs (eq. 7), summed into ``mass``, ``sum_x``, ``sum_y`` (eqs. 8-9) or painted
    into ``owner``."""
    xlo = (ix0 + 0.5) * dx
    xhi = (ix1 - 0.5) * dx
    half_inv_dx = 0.5 / dx
    tau0, tau1 = _tie_margin(team, xlo, xhi, tol)
    paint = owner.size > 0
    n = 0
    for iy in range(iy0, iy1):
        yc = (iy + 0.5) * dy
        dmax = _row_bound(pos, b, yc, dx, runs, n)
        for k in range(team.x.shape[0]):
            ey = yc - team.y[k]
            e_row[k] = ey * ey
        nh = _lower_envelope(team, ng, e_row, dmax, xlo, xhi, half_inv_dx, hull)
        n = _walk_envelope(nh, ix0, ix1, dx, tau0, tau1, hull, team, e_row, runs)
        for r in range(n):
            j = runs.owner[r]
            if paint:
                for ix in range(runs.start[r], runs.end[r]):
                    owner[b, iy, ix] = j
                continue
            w, wx = _run_sums(phi, b, map_of_agent[j], iy, runs.start[r], runs.end[r], dx)
            mass[b, j] += w
            sum_x[b, j] += wx
            sum_y[b, j] += w * yc


@kernel
def _voronoi_pass(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                  mass, sum_x, sum_y, owner):
    """Shared body of :func:`voronoi_moments` and :func:`voronoi_owner`: the work arrays,
    then :func:`_team_pass` for every copy and team. Paints ``owner``, or, when it is empty,
    sums the moments (one compiled pass for both)."""
    if not owner.size:
        mass[:] = 0.0
        sum_x[:] = 0.0
        sum_y[:] = 0.0
    nx = 0
    for t in range(rects.shape[0]):  # (a loop: numba's array max costs ~1 s to compile)
        nx = max(nx, rects[t, 1])
    width = 2 * nx + 4
    runs = Runs(np.empty(width, dtype=np.int64), np.empty(width, dtype=np.int64),
                np.empty(width, dtype=np.int64))
    nmax = members.shape[1]
    e_row = np.empty(nmax)
    hull = Hull(np.empty(nmax), np.empty(nmax), np.empty(nmax), np.empty(nmax, dtype=np.int64),
                np.zeros(nmax, dtype=np.bool_), np.empty(nmax, dtype=np.int64),
                np.empty(nmax, dtype=np.int64), np.empty(nmax))
    # agents closer than this in x form one group: between groups the exact distance
    # difference changes by >= 2 tol dx per cell, far above rounding, so the float comparison
    # flips once along a row; inside a group the owner is resolved with exact distances
    group_tol = 1e-4 * dx
    for b in range(pos.shape[0]):
        for t in range(rects.shape[0]):
            team, ng = _team_sorted(pos, b, members[t], n_members[t], group_tol)
            _team_pass(pos, phi, map_of_agent, b, rects[t, 0], rects[t, 1], rects[t, 2],
                       rects[t, 3], dx, dy, group_tol, team, ng, e_row, hull, runs, mass,
                       sum_x, sum_y, owner)


# ----------------------------------------------------------------------------- public kernels
@kernel
def voronoi_moments(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                    mass, sum_x, sum_y):
    """Voronoi masses and first moments of every agent's cell (eqs. 8-9), row envelopes.

    Each team's domain cells are assigned to the team's nearest agent (ties to the lower agent
    index, exactly as the brute force :func:`voronoi_moments_bruteforce` decides them);
    agent ``j`` accumulates ``phi`` of its own map ``map_of_agent[j]`` over its cell.

    Args:
        pos: ``(B, N, 2)``; phi: ``(B, M, ny, nx)``; map_of_agent: ``(N,)``;
        members: ``(T, max_team)`` agent ids per team, ascending (-1 padded);
        n_members: ``(T,)``; rects: ``(T, 4)`` ``[ix0, ix1, iy0, iy1]``.
        mass, sum_x, sum_y: ``(B, N)`` outputs (zeroed here): ``mass[b, j] = sum phi`` (without
            the cell area ``delta``), ``sum_x``, ``sum_y`` the ``phi``-weighted sums of the
            cell centres.
    """
    _voronoi_pass(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                  mass, sum_x, sum_y, np.empty((0, 0, 0), dtype=np.int64))


@kernel
def voronoi_mass_centroid(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                          mass, centroid):
    """:func:`voronoi_moments` finished: ``mass (B, N) = A_i = sum phi delta`` (eq. 8) and
    ``centroid (B, N, 2) = C_i`` (eq. 9), NaN where ``A_i = 0`` (one call from Python)."""
    nb, na = pos.shape[0], pos.shape[1]
    sx = np.empty((nb, na))
    sy = np.empty((nb, na))
    _voronoi_pass(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                  mass, sx, sy, np.empty((0, 0, 0), dtype=np.int64))
    area = dx * dy
    for b in range(nb):
        for i in range(na):
            m = mass[b, i]
            if m > 0.0:
                centroid[b, i, 0] = sx[b, i] / m
                centroid[b, i, 1] = sy[b, i] / m
            else:
                centroid[b, i, 0] = np.nan
                centroid[b, i, 1] = np.nan
            mass[b, i] = m * area


@kernel
def voronoi_owner(pos, members, n_members, rects, dx, dy, owner):
    """``owner (B, ny, nx)``: the Voronoi owner of every cell of every team's domain, by the
    same row envelopes as :func:`voronoi_moments` (cells outside every domain untouched)."""
    z = np.empty((1, 1), dtype=np.float64)
    _voronoi_pass(pos, np.empty((1, 1, 1, 1)), np.zeros(1, dtype=np.int64), members,
                  n_members, rects, dx, dy, z, z, z, owner)
