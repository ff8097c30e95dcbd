"""Compiled (numba) inner loops of the simulation core.

Every kernel has a plain reference twin in ``tests/reference.py`` and a test holding the two
equal. Arrays carry the batch axis first: ``pos (B, N, 2)``, maps ``(B, M, ny, nx)``.

* :func:`unicycle_step`: the kinematics (sec. 2, eq. 10), twin of
  :func:`csc_env.core.models.unicycle_step`.
* :func:`sense_shared`: sense, fuse and update ``phi`` for teams that share one map (the
  fully connected consensus / sum fast path); :func:`sense_per_agent`: the looks of every agent
  into increment maps, for the general fusion done in :class:`~csc_env.core.Simulation`.
* :func:`voronoi_moments` / :func:`voronoi_mass_centroid` / :func:`voronoi_owner`: the Voronoi
  partition of each team's sub-area by row envelopes (each agent owns one contiguous run of a
  grid row; see ``docs/core.md``), exact to the brute force :func:`voronoi_moments_bruteforce`,
  ties to the lower agent index.

Random numbers: sensor observations use a counter-based generator: the uniform for agent ``i``
looking at cell ``(iy, ix)`` at step ``k`` is a fixed hash of ``(key, k, i, iy * nx + ix)``,
with ``key`` derived from the sensor seed through ``numpy.random.SeedSequence``. A mission's
observations therefore do not depend on how many copies run beside it, in which order agents
are processed, or which process runs it.

Numba note: helpers that take many arrays are avoided in hot loops (passing an array costs
reference counting), so the Voronoi pass is one function.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "mix64",
    "uniform01",
    "sense_shared",
    "sense_per_agent",
    "voronoi_moments",
    "voronoi_moments_bruteforce",
    "voronoi_owner",
    "voronoi_mass_centroid",
    "unicycle_step",
    "agent_stream",
    "cell_uniform",
]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2^-53


@njit(cache=True, inline="always")
def mix64(z):
    """SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mixer."""
    z = (z + _GOLDEN)
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def uniform01(key, step, agent, cell):
    """Uniform in [0, 1) for (key, step, agent, cell): three chained SplitMix64 rounds.

    ``u = (mix(mix(mix(key ^ step) ^ agent) ^ cell) >> 11) * 2^-53``; the first two rounds
    depend on ``(key, step, agent)`` only, so the kernels hoist them out of the cell loop
    (:func:`agent_stream` then :func:`cell_uniform`), with the same result.
    """
    return cell_uniform(agent_stream(key, step, agent), cell)


@njit(cache=True, inline="always")
def agent_stream(key, step, agent):
    """The first two rounds of :func:`uniform01`: the per-(step, agent) stream state."""
    h = mix64(key ^ np.uint64(step))
    return mix64(h ^ np.uint64(agent))


@njit(cache=True, inline="always")
def cell_uniform(h, cell):
    """The last round of :func:`uniform01` for one cell of a stream ``h``."""
    return float(mix64(h ^ np.uint64(cell)) >> _S11) * _INV53


@njit(cache=True)
def _bbox(x, lo_idx, hi_idx, d, r):
    """Cell index range [a, b) whose centres can lie within ``r`` of ``x``, clipped to [lo, hi)."""
    a = int(math.ceil((x - r) / d - 0.5))
    b = int(math.floor((x + r) / d - 0.5)) + 1
    if a < lo_idx:
        a = lo_idx
    if b > hi_idx:
        b = hi_idx
    return a, b


@njit(cache=True)
def sense_shared(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                 inc_hit, inc_miss, scale, k_phi, log_odds, phi, team_phi_sum, first_sight, looks):
    """Sense, fuse and update the uncertainty for teams that share one map (fast path).

    With every member of a team in communication range, consensus (eq. 5) leaves all maps of the
    team equal and ``Q_team += (1/N_t) sum_j v_j``; ``sum`` fusion gives ``Q_team += sum_j v_j``.
    Teams own disjoint sub-areas and observe only their own, so one ``(ny, nx)`` map per copy
    holds every team's map on its own sub-area. Per look (eq. 4): ``v = ln(q/p)`` if ``Z = 1``,
    ``ln((1-q)/(1-p))`` if ``Z = 0``; ``Z ~ Bernoulli(p)`` on a target cell, ``Bernoulli(q)``
    elsewhere, for every cell whose centre lies within ``R_s`` (eq. 1).

    Args:
        step: step index ``k >= 1`` of these observations.
        keys: ``(B,)`` uint64 sensor keys.
        pos: ``(B, N, 2)`` positions after the move.
        team_of_agent: ``(N,)``.
        rects: ``(T, 4)`` team domains ``[ix0, ix1, iy0, iy1]``.
        r2: ``R_s ** 2``.
        target_id: ``(B, ny, nx)`` index of the target in a cell, -1 for none.
        inc_hit, inc_miss: ``ln(q/p)`` and ``ln((1-q)/(1-p))``.
        scale: ``(T,)`` factor on each increment: ``1/N_t`` (consensus) or 1 (sum).
        log_odds: ``(B, ny, nx)`` ``Q``, updated in place.
        phi: ``(B, ny, nx)`` uncertainty ``exp(-k_phi |Q|)`` (eq. 6), updated in place.
        team_phi_sum: ``(B, T)`` summed uncertainty over each team's domain, updated in place.
        first_sight: ``(B, n_targets)`` step of the first ``Z = 1`` on each target, -1 if none.
        looks: ``(B, N)`` int, set to the number of cells each agent observed this step.
    """
    nb, na = pos.shape[0], pos.shape[1]
    r = math.sqrt(r2)
    nx = log_odds.shape[2]
    for b in range(nb):
        key = keys[b]
        for i in range(na):
            t = team_of_agent[i]
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            ix0, ix1 = _bbox(x, rects[t, 0], rects[t, 1], dx, r)
            iy0, iy1 = _bbox(y, rects[t, 2], rects[t, 3], dy, r)
            v_hit = scale[t] * inc_hit
            v_miss = scale[t] * inc_miss
            # phi factors of one look on the positive / negative side of Q = 0; used only when
            # Q stays at least |v| away from 0 (so phi stays < 1 under rounding)
            a_min = max(abs(v_hit), abs(v_miss))
            f_pos_hit = math.exp(-k_phi * v_hit)
            f_pos_miss = math.exp(-k_phi * v_miss)
            f_neg_hit = math.exp(k_phi * v_hit)
            f_neg_miss = math.exp(k_phi * v_miss)
            h = agent_stream(key, step, i)
            n_look = 0
            acc = 0.0
            for iy in range(iy0, iy1):
                ddy = (iy + 0.5) * dy - y
                rem = r2 - ddy * ddy
                if rem < 0.0:
                    continue
                # cells of this row that can be within R_s (one spare on each side; the
                # exact test below decides)
                hw = math.sqrt(rem)
                a = max(ix0, int(math.floor((x - hw) / dx - 0.5)))
                e = min(ix1, int(math.floor((x + hw) / dx - 0.5)) + 2)
                for ix in range(a, e):
                    ddx = (ix + 0.5) * dx - x
                    if ddx * ddx + ddy * ddy <= r2:
                        n_look += 1
                        tid = target_id[b, iy, ix]
                        u = cell_uniform(h, iy * nx + ix)
                        q_old = log_odds[b, iy, ix]
                        hit = u < (p if tid >= 0 else q)
                        if hit:
                            qv = q_old + v_hit
                            if tid >= 0 and first_sight[b, tid] < 0:
                                first_sight[b, tid] = step
                        else:
                            qv = q_old + v_miss
                        log_odds[b, iy, ix] = qv
                        # uncertainty (eq. 6) after every look (the deltas of a cell seen by
                        # several agents telescope to its final value). Away from Q = 0,
                        # exp(-k|Q + v|) = exp(-k|Q|) exp(-+k v): one multiplication
                        old = phi[b, iy, ix]
                        if qv >= a_min:
                            new = old * (f_pos_hit if hit else f_pos_miss) if q_old > 0.0 \
                                else math.exp(-k_phi * qv)
                        elif qv <= -a_min:
                            new = old * (f_neg_hit if hit else f_neg_miss) if q_old < 0.0 \
                                else math.exp(k_phi * qv)
                        else:
                            new = math.exp(-k_phi * abs(qv))
                        acc += new - old
                        phi[b, iy, ix] = new
            looks[b, i] = n_look
            team_phi_sum[b, t] += acc


@njit(cache=True)
def sense_per_agent(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                    inc_hit, inc_miss, increments, first_sight, looks):
    """Draw every agent's looks and write its increments ``v_i`` (eq. 4) into ``increments``.

    The general path (finite communication range, or no fusion): fusion is done afterwards on
    whole maps. ``increments`` is ``(B, N, ny, nx)`` and must be zero on entry.
    The random draws are the same as in :func:`sense_shared`; ``looks`` as there.
    """
    nb, na = pos.shape[0], pos.shape[1]
    r = math.sqrt(r2)
    nx = increments.shape[3]
    for b in range(nb):
        key = keys[b]
        for i in range(na):
            t = team_of_agent[i]
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            ix0, ix1 = _bbox(x, rects[t, 0], rects[t, 1], dx, r)
            iy0, iy1 = _bbox(y, rects[t, 2], rects[t, 3], dy, r)
            h = agent_stream(key, step, i)
            n_look = 0
            for iy in range(iy0, iy1):
                ddy = (iy + 0.5) * dy - y
                for ix in range(ix0, ix1):
                    ddx = (ix + 0.5) * dx - x
                    if ddx * ddx + ddy * ddy <= r2:
                        n_look += 1
                        tid = target_id[b, iy, ix]
                        u = cell_uniform(h, iy * nx + ix)
                        if u < (p if tid >= 0 else q):
                            increments[b, i, iy, ix] += inc_hit
                            if tid >= 0 and first_sight[b, tid] < 0:
                                first_sight[b, tid] = step
                        else:
                            increments[b, i, iy, ix] += inc_miss
            looks[b, i] = n_look


@njit(cache=True)
def voronoi_moments_bruteforce(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                    mass, sum_x, sum_y):
    """Voronoi masses and first moments (eqs. 8-9) by brute force: every cell x every agent.

    Same arguments and outputs as :func:`voronoi_moments`; kept as its slow twin (benchmarks
    and tests). Summation order per agent is row-major, so the two agree to rounding.

    Each team's domain cells are assigned to the team's nearest agent (ties to the lower agent
    index); agent ``j`` accumulates ``phi`` of its own map ``map_of_agent[j]`` over its cell.
    Outputs (zeroed here): ``mass[b, j] = sum phi`` (without the cell area ``delta``),
    ``sum_x``, ``sum_y`` the ``phi``-weighted sums of the cell centres.
    """
    nb = pos.shape[0]
    nt = rects.shape[0]
    mass[:] = 0.0
    sum_x[:] = 0.0
    sum_y[:] = 0.0
    for b in range(nb):
        for t in range(nt):
            nm = n_members[t]
            for iy in range(rects[t, 2], rects[t, 3]):
                yc = (iy + 0.5) * dy
                for ix in range(rects[t, 0], rects[t, 1]):
                    xc = (ix + 0.5) * dx
                    best = -1
                    bd = np.inf
                    for m in range(nm):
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


_EPS = 2.220446049250313e-16


@njit(cache=True)
def _group_min(p, xc, hgs, hge, sx, srt, e_row):
    """``(d, owner)``: the exact float distance of the nearest member of hull group ``p`` to the
    cell centre ``(xc, y_c)`` and its agent index (lowest index among equal distances), as the
    brute force computes them. Used only for groups whose owner may change along the row."""
    dmin = np.inf
    owner = -1
    for k in range(hgs[p], hge[p]):
        ex = xc - sx[k]
        d = ex * ex + e_row[k]
        if d < dmin or (d == dmin and srt[k] < owner):
            dmin = d
            owner = srt[k]
    return dmin, owner


@njit(cache=True)
def _team_sorted(pos, b, members, nm, tol):
    """Team members sorted by x (stable: ties by index), grouped where consecutive x differ
    by at most ``tol`` (near-parallel lines, whose breakpoints rounding would blur)."""
    xs = np.empty(nm)
    for m in range(nm):
        xs[m] = pos[b, members[m], 0]
    order = np.argsort(xs, kind="mergesort")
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
    return srt, sx, sy, gs, ge, ng


@njit(cache=True)
def _voronoi_pass(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                  mass, sum_x, sum_y, owner, want_moments):
    """Shared body of :func:`voronoi_moments` and :func:`voronoi_owner` (one function, no
    per-row calls: passing arrays to helpers costs reference counting in numba)."""
    nb = pos.shape[0]
    nt = rects.shape[0]
    if want_moments:
        mass[:] = 0.0
        sum_x[:] = 0.0
        sum_y[:] = 0.0
    nx = 0
    for t in range(nt):
        nx = max(nx, rects[t, 1])
    rs = np.empty(2 * nx + 4, dtype=np.int64)
    re = np.empty(2 * nx + 4, dtype=np.int64)
    ro = np.empty(2 * nx + 4, dtype=np.int64)
    half_inv_dx = 0.5 / dx
    # agents closer than this in x form one group: between groups the exact distance
    # difference changes by >= 2 tol dx per cell, far above rounding, so the float comparison
    # flips once along a row; inside a group the owner is resolved with exact distances
    group_tol = 1e-4 * dx
    nmax = members.shape[1]
    e_row = np.empty(nmax)
    hX = np.empty(nmax)
    hC = np.empty(nmax)
    hfs = np.empty(nmax)
    he1 = np.empty(nmax)
    hbest = np.empty(nmax, dtype=np.int64)
    hflag = np.zeros(nmax, dtype=np.bool_)
    hgs = np.empty(nmax, dtype=np.int64)
    hge = np.empty(nmax, dtype=np.int64)
    for b in range(nb):
        for t in range(nt):
            nm = n_members[t]
            srt, sx, sy, gs, ge, ng = _team_sorted(pos, b, members[t], nm, group_tol)
            ix0, ix1 = rects[t, 0], rects[t, 1]
            xlo = (ix0 + 0.5) * dx
            xhi = (ix1 - 0.5) * dx
            n = 0
            for iy in range(rects[t, 2], rects[t, 3]):
                yc = (iy + 0.5) * dy
                # bound on every cell's nearest distance in this row: the previous row's owner
                # of the cell's run is at most this far (d is convex in x along a run); an
                # agent with (y_c - y_j)^2 above it is strictly farther than the nearest at
                # every cell, so it cannot own or tie (the margin covers rounding)
                dmax = np.inf
                if n > 0:
                    dmax = 0.0
                    for r in range(n):
                        j = ro[r]
                        ey = yc - pos[b, j, 1]
                        ea = (rs[r] + 0.5) * dx - pos[b, j, 0]
                        eb = (re[r] - 0.5) * dx - pos[b, j, 0]
                        d = max(ea * ea, eb * eb) + ey * ey
                        if d > dmax:
                            dmax = d
                    dmax = dmax * (1.0 + 1e-9) + 1e-9
                # ---- the row's lower envelope of lines -2 x_g x + x_g^2 + e_g, by group
                for k in range(nm):
                    ey = yc - sy[k]
                    e_row[k] = ey * ey
                nh = 0
                for g in range(ng):
                    a0, a1 = gs[g], ge[g]
                    kb = a0
                    e1 = e_row[a0]
                    flag = False
                    if a1 - a0 > 1:
                        for k in range(a0 + 1, a1):
                            e = e_row[k]
                            if e < e1 or (e == e1 and srt[k] < srt[kb]):
                                e1 = e
                                kb = k
                        # the best member (least e) is nearer than every other member at
                        # every cell of the row unless some e_k - e1 is within what the x
                        # spread and rounding can make up: then resolve cell by cell
                        span = sx[a1 - 1] - sx[a0]
                        L = max(abs(xlo - sx[kb]), abs(xhi - sx[kb])) + span
                        lim = 2.0 * span * (L + span)
                        for k in range(a0, a1):
                            if k != kb:
                                ek = e_row[k]
                                if ek - e1 - lim <= 8.0 * _EPS * (L * L + ek):
                                    flag = True
                                    break
                    X = sx[kb]
                    best = srt[kb]
                    if e1 > dmax:
                        continue
                    C = X * X + e1
                    while nh >= 2:
                        # drop the last line when its interval [x_ab, x_bc] is empty
                        # (strictly: a line touching at one point stays, for ties)
                        if (C - hC[nh - 1]) * (hX[nh - 1] - hX[nh - 2]) < \
                                (hC[nh - 1] - hC[nh - 2]) * (X - hX[nh - 1]):
                            nh -= 1
                        else:
                            break
                    hX[nh] = X
                    hC[nh] = C
                    he1[nh] = e1
                    hbest[nh] = best
                    hflag[nh] = flag
                    hgs[nh] = a0
                    hge[nh] = a1
                    nh += 1
                # breakpoint estimates first: independent divisions pipeline, while inside
                # the walk each would wait for the previous one
                for k in range(nh - 1):
                    hfs[k] = (hC[k + 1] - hC[k]) / (hX[k + 1] - hX[k]) * half_inv_dx - 0.5
                # ---- walk the envelope: runs [rs, re) of one owner ro
                n = 0
                cur = ix0
                p = 0
                while True:
                    tie = False  # exact float tie of lines p and p+1 at cell s-1
                    if p + 1 < nh:
                        q = p + 1
                        fs = hfs[p]
                        if fs < cur - 1.0:
                            s = cur
                        elif fs > ix1:
                            s = ix1
                        else:
                            s = min(max(int(math.floor(fs)) + 1, cur), ix1)
                        # place the breakpoint with the exact float distances: s is the
                        # first cell where q is strictly nearer
                        while s > cur:
                            xc = (s - 0.5) * dx
                            if hflag[p]:
                                dp = _group_min(p, xc, hgs, hge, sx, srt, e_row)[0]
                            else:
                                ep = xc - hX[p]
                                dp = ep * ep + he1[p]
                            if hflag[q]:
                                dq = _group_min(q, xc, hgs, hge, sx, srt, e_row)[0]
                            else:
                                eq = xc - hX[q]
                                dq = eq * eq + he1[q]
                            if dq < dp:
                                s -= 1
                            else:
                                tie = dq == dp
                                break
                        if s == cur or not tie:
                            while s < ix1:
                                xc = (s + 0.5) * dx
                                if hflag[p]:
                                    dp = _group_min(p, xc, hgs, hge, sx, srt, e_row)[0]
                                else:
                                    ep = xc - hX[p]
                                    dp = ep * ep + he1[p]
                                if hflag[q]:
                                    dq = _group_min(q, xc, hgs, hge, sx, srt, e_row)[0]
                                else:
                                    eq = xc - hX[q]
                                    dq = eq * eq + he1[q]
                                if dq < dp:
                                    break
                                tie = dq == dp
                                s += 1
                    else:
                        s = ix1
                    if s > cur:
                        if hflag[p]:
                            c = cur  # the group's owner may change: cell by cell
                        elif tie:
                            c = s - 1  # the last cell is a breakpoint tie
                        else:
                            c = s
                        if c > cur:  # owner hbest[p], no tie possible
                            o = hbest[p]
                            if n > 0 and ro[n - 1] == o and re[n - 1] == cur:
                                re[n - 1] = c
                            else:
                                rs[n] = cur
                                re[n] = c
                                ro[n] = o
                                n += 1
                        while c < s:
                            xc = (c + 0.5) * dx
                            if hflag[p]:
                                dp, o = _group_min(p, xc, hgs, hge, sx, srt, e_row)
                            else:
                                ep = xc - hX[p]
                                dp = ep * ep + he1[p]
                                o = hbest[p]
                            r = p + 1
                            while r < nh:
                                if hflag[r]:
                                    dr, o2 = _group_min(r, xc, hgs, hge, sx, srt, e_row)
                                else:
                                    er = xc - hX[r]
                                    dr = er * er + he1[r]
                                    o2 = hbest[r]
                                if dr != dp:
                                    break
                                if o2 < o:
                                    o = o2
                                r += 1
                            if n > 0 and ro[n - 1] == o and re[n - 1] == c:
                                re[n - 1] = c + 1
                            else:
                                rs[n] = c
                                re[n] = c + 1
                                ro[n] = o
                                n += 1
                            c += 1
                        cur = s
                    if s >= ix1 or p + 1 >= nh:
                        break
                    p += 1
                # ---- sum each run (4 independent chains; deterministic order)
                for r in range(n):
                    j = ro[r]
                    if not want_moments:
                        for ix in range(rs[r], re[r]):
                            owner[b, iy, ix] = j
                        continue
                    mj = map_of_agent[j]
                    w0 = w1 = w2 = w3 = 0.0
                    x0 = x1 = x2 = x3 = 0.0
                    ix = rs[r]
                    end = re[r]
                    while ix + 4 <= end:
                        v0 = phi[b, mj, iy, ix]
                        v1 = phi[b, mj, iy, ix + 1]
                        v2 = phi[b, mj, iy, ix + 2]
                        v3 = phi[b, mj, iy, ix + 3]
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
                        v0 = phi[b, mj, iy, ix]
                        w0 += v0
                        x0 += v0 * ((ix + 0.5) * dx)
                        ix += 1
                    sw = (w0 + w1) + (w2 + w3)
                    mass[b, j] += sw
                    sum_x[b, j] += (x0 + x1) + (x2 + x3)
                    sum_y[b, j] += sw * yc


@njit(cache=True)
def voronoi_moments(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                    mass, sum_x, sum_y):
    """Voronoi masses and first moments of every agent's cell (eqs. 8-9), row envelopes.

    Each team's domain cells are assigned to the team's nearest agent (ties to the lower agent
    index, exactly as the brute force :func:`voronoi_moments_bruteforce` decides them);
    agent ``j`` accumulates ``phi`` of its own map ``map_of_agent[j]`` over its cell.

    Per grid row ``y_c``, ``||mu_c - mu_j||^2 = x^2 + (-2 x_j x + x_j^2 + (y_c - y_j)^2)``: the
    nearest agent along the row is the lower envelope of lines in ``x``, so each agent owns one
    contiguous run of the row. The envelope (convex-hull trick over agents sorted by ``x_j``)
    costs ``O(N_t)`` per row; the runs are then summed without any distance test.

    Args:
        pos: ``(B, N, 2)``; phi: ``(B, M, ny, nx)``; map_of_agent: ``(N,)``;
        members: ``(T, max_team)`` agent ids per team, ascending (-1 padded);
        n_members: ``(T,)``; rects: ``(T, 4)`` ``[ix0, ix1, iy0, iy1]``.
        mass, sum_x, sum_y: ``(B, N)`` outputs (zeroed here): ``mass[b, j] = sum phi`` (without
            the cell area ``delta``), ``sum_x``, ``sum_y`` the ``phi``-weighted sums of the
            cell centres.
    """
    _voronoi_pass(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                  mass, sum_x, sum_y, np.empty((1, 1, 1), dtype=np.int64), True)


@njit(cache=True)
def voronoi_mass_centroid(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                          mass, centroid):
    """:func:`voronoi_moments` finished: ``mass (B, N) = A_i = sum phi delta`` (eq. 8) and
    ``centroid (B, N, 2) = C_i`` (eq. 9), NaN where ``A_i = 0`` (one call from Python)."""
    nb, na = pos.shape[0], pos.shape[1]
    sx = np.empty((nb, na))
    sy = np.empty((nb, na))
    _voronoi_pass(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                  mass, sx, sy, np.empty((1, 1, 1), dtype=np.int64), True)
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


@njit(cache=True)
def voronoi_owner(pos, members, n_members, rects, dx, dy, owner):
    """``owner (B, ny, nx)``: the Voronoi owner of every cell of every team's domain, by the
    same row envelopes as :func:`voronoi_moments` (cells outside every domain untouched)."""
    z = np.empty((1, 1), dtype=np.float64)
    _voronoi_pass(pos, np.empty((1, 1, 1, 1)), np.zeros(1, dtype=np.int64), members,
                  n_members, rects, dx, dy, z, z, z, owner, False)


@njit(cache=True)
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
            if u > turn_rate_max:
                u = turn_rate_max
            elif u < -turn_rate_max:
                u = -turn_rate_max
            psi = heading[b, i] + u * dt
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            nxp = x + step * math.cos(psi)
            nyp = y + step * math.sin(psi)
            hit = False
            if reflect:
                out_x = nxp < 0.0 or nxp > width
                out_y = nyp < 0.0 or nyp > height
                if out_x or out_y:
                    hit = True
                    if out_x:
                        psi = math.pi - psi
                    if out_y:
                        psi = -psi
                    nxp = x + step * math.cos(psi)
                    nyp = y + step * math.sin(psi)
                    # a UAV on one wall flying along it can be put a hair outside it by the
                    # rounding of the mirrored heading: mirror off that wall too
                    out_x = nxp < 0.0 or nxp > width
                    out_y = nyp < 0.0 or nyp > height
                    if out_x or out_y:
                        if out_x:
                            psi = math.pi - psi
                        if out_y:
                            psi = -psi
                        nxp = x + step * math.cos(psi)
                        nyp = y + step * math.sin(psi)
            new_pos[b, i, 0] = nxp
            new_pos[b, i, 1] = nyp
            w = (psi + math.pi) % two_pi - math.pi
            new_heading[b, i] = w
            reflected[b, i] = hit
    return bad
