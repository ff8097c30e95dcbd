"""Plain, slow reference twins of the core's fast kernels (VMAS-style).

Written from docs/model.md, independently of the compiled kernels (``csc_env/core/rng.py``,
``sensing.py``, ``voronoi.py``, ``kinematics.py``): loops over every cell and every agent,
Python integers for the hash, the Bayes update in probability form. Tests hold the fast code
equal to these.
"""

from __future__ import annotations

import math

import numpy as np

MASK64 = (1 << 64) - 1


# ----------------------------------------------------------------------------- random numbers
def mix64(z: int) -> int:
    """SplitMix64 finaliser on Python ints, masked to 64 bits."""
    z = (z + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def uniform01(key: int, step: int, agent: int, cell: int) -> float:
    """The sensor's uniform for (key, step, agent, flat cell index ``iy * nx + ix``)."""
    h = mix64(int(key) ^ int(step))
    h = mix64(h ^ int(agent))
    h = mix64(h ^ int(cell))
    return (h >> 11) * (2.0 ** -53)


# ----------------------------------------------------------------------------- sensor model
def footprint_cells(x, y, radius, dx, dy, nx, ny, rect):
    """Cells ``(iy, ix)`` of the own domain ``rect = (ix0, ix1, iy0, iy1)`` whose centre lies
    within ``radius`` of ``(x, y)``: a loop over every cell of the region (eq. 1)."""
    ix0, ix1, iy0, iy1 = (int(v) for v in rect)
    out = []
    for iy in range(ny):
        for ix in range(nx):
            if not (ix0 <= ix < ix1 and iy0 <= iy < iy1):
                continue
            cx = (ix + 0.5) * dx
            cy = (iy + 0.5) * dy
            if (cx - x) ** 2 + (cy - y) ** 2 <= radius * radius:
                out.append((iy, ix))
    return out


def bayes_update(prob: float, z: int, p: float, q: float) -> float:
    """Eq. 2: posterior of a target in a cell after one observation ``z``.

    ``P+ = L1 P / (L1 P + L0 (1 - P))`` with ``L1 = p^z (1-p)^(1-z)``, ``L0 = q^z (1-q)^(1-z)``.
    """
    l1 = p if z else 1.0 - p
    l0 = q if z else 1.0 - q
    return l1 * prob / (l1 * prob + l0 * (1.0 - prob))


def log_odds(prob: float) -> float:
    """Eq. 3: ``Q = ln(1/P - 1)``."""
    return math.log(1.0 / prob - 1.0)


def look_increment(z: int, p: float, q: float) -> float:
    """The log-odds change of one look, from the probability form (eq. 2 -> eq. 3).

    Evaluated at ``P = 1/2`` (the change does not depend on ``P``; there it is best conditioned).
    """
    return log_odds(bayes_update(0.5, z, p, q)) - log_odds(0.5)


def agent_looks(sim, b, i, pos):
    """``[(iy, ix, z, is_target)]`` of agent ``i`` of copy ``b`` at ``pos`` in step ``sim.k``."""
    g = sim.grid
    t = int(sim.layout.team_of_agent[i])
    rect = sim.layout.rects[t]
    key = int(sim.keys[b])
    out = []
    for iy, ix in footprint_cells(pos[0], pos[1], sim.footprint_radius, g.dx, g.dy,
                                  g.nx, g.ny, rect):
        target = bool(sim.target_id[b, iy, ix] >= 0)
        u = uniform01(key, sim.k, i, iy * g.nx + ix)
        z = int(u < (sim.p if target else sim.q))
        out.append((iy, ix, z, target))
    return out


def reference_sense(sim, prev_log_odds, prev_first_sight):
    """Reference of one sensing + fusion step of ``sim`` (already stepped to ``sim.k``).

    Args:
        sim: the simulation after ``step`` (positions, keys, layout, targets are read).
        prev_log_odds: ``(B, M, ny, nx)`` maps before the step.
        prev_first_sight: ``(B, N_T)`` before the step.

    Returns:
        dict with ``log_odds (B, M, ny, nx)``, ``phi``, ``team_phi_sum (B, T)``,
        ``first_sight``, ``looks (B, N)``.
    """
    B, N = sim.batch, sim.n_agents
    lay = sim.layout
    Q = prev_log_odds.copy()
    first = prev_first_sight.copy()
    looks = np.zeros((B, N), dtype=np.int64)
    ny, nx = sim.grid.ny, sim.grid.nx
    for b in range(B):
        # increments v_i per agent (eq. 4, via eq. 2)
        inc = np.zeros((N, ny, nx))
        for i in range(N):
            seen = agent_looks(sim, b, i, sim.pos[b, i])
            looks[b, i] = len(seen)
            for iy, ix, z, target in seen:
                inc[i, iy, ix] += look_increment(z, sim.p, sim.q)
                if z and target:
                    tid = sim.target_id[b, iy, ix]
                    if first[b, tid] < 0:
                        first[b, tid] = sim.k
        for t in range(lay.n_teams):
            members = [i for i in range(N) if lay.team_of_agent[i] == t]
            n = len(members)
            ix0, ix1, iy0, iy1 = lay.rects[t]
            if sim.shared:
                # one map: consensus adds (1/N) sum v, sum adds sum v (all in range)
                scale = 1.0 / n if sim.fusion == "consensus" else 1.0
                for i in members:
                    Q[b, 0, iy0:iy1, ix0:ix1] += scale * inc[i, iy0:iy1, ix0:ix1]
                continue
            adj = neighbours(sim.pos[b, members], sim.comm_range)
            new = {}
            for a, i in enumerate(members):
                if sim.fusion == "none":
                    new[i] = Q[b, i] + inc[i]
                elif sim.fusion == "sum":
                    acc = Q[b, i].copy()
                    for c, j in enumerate(members):
                        if adj[a][c]:
                            acc = acc + inc[j]
                    new[i] = acc
                else:
                    w = consensus_weights(adj)
                    acc = np.zeros((ny, nx))
                    for c, j in enumerate(members):
                        acc = acc + w[a][c] * (Q[b, j] + inc[j])
                    new[i] = acc
            for i in members:
                Q[b, i, iy0:iy1, ix0:ix1] = new[i][iy0:iy1, ix0:ix1]
    phi = np.exp(-sim.k_phi * np.abs(Q))
    team_q = team_map(sim, Q)
    team_phi = np.exp(-sim.k_phi * np.abs(team_q))
    sums = np.zeros((B, lay.n_teams))
    for b in range(B):
        for t, (ix0, ix1, iy0, iy1) in enumerate(lay.rects):
            sums[b, t] = sum(team_phi[b, iy, ix] for iy in range(iy0, iy1)
                             for ix in range(ix0, ix1))
    return {"log_odds": Q, "phi": phi, "team_phi_sum": sums, "first_sight": first,
            "looks": looks}


def team_map(sim, Q):
    """``(B, ny, nx)`` each team's map on its domain: the mean of its agents' maps."""
    out = sim.log_odds0.copy()
    lay = sim.layout
    for t, (ix0, ix1, iy0, iy1) in enumerate(lay.rects):
        if Q.shape[1] == 1:
            out[:, iy0:iy1, ix0:ix1] = Q[:, 0, iy0:iy1, ix0:ix1]
        else:
            idx = [i for i in range(sim.n_agents) if lay.team_of_agent[i] == t]
            out[:, iy0:iy1, ix0:ix1] = Q[:, idx, iy0:iy1, ix0:ix1].mean(axis=1)
    return out


# ----------------------------------------------------------------------------- fusion
def neighbours(pos, comm_range):
    """Adjacency (with self) as nested lists: ``||mu_i - mu_j|| <= R_c``."""
    n = len(pos)
    out = [[False] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            if comm_range is None:
                out[i][j] = True
            else:
                d2 = (pos[i][0] - pos[j][0]) ** 2 + (pos[i][1] - pos[j][1]) ** 2
                out[i][j] = d2 <= comm_range * comm_range
    return out


def consensus_weights(adj):
    """Eq. 5 by hand: ``w_ij = 1/N`` for neighbours ``j != i``, ``w_ii = 1 - (n_i - 1)/N``."""
    n = len(adj)
    w = [[0.0] * n for _ in range(n)]
    for i in range(n):
        n_i = sum(1 for j in range(n) if adj[i][j])
        for j in range(n):
            if j == i:
                w[i][j] = 1.0 - (n_i - 1) / n
            elif adj[i][j]:
                w[i][j] = 1.0 / n
    return w


# ----------------------------------------------------------------------------- Voronoi
def voronoi_owner(pos, team_members, team_sizes, rects, grid):
    """``(B, ny, nx)`` brute-force nearest agent of the cell's team (numpy, ties to the lower
    index: ``argmin`` takes the first of equal distances, members are ascending); -1 outside
    every domain."""
    B = pos.shape[0]
    own = -np.ones((B, grid.ny, grid.nx), dtype=np.int64)
    xs = (np.arange(grid.nx) + 0.5) * grid.dx
    ys = (np.arange(grid.ny) + 0.5) * grid.dy
    for b in range(B):
        for t, (ix0, ix1, iy0, iy1) in enumerate(rects):
            mem = np.asarray(team_members[t][: team_sizes[t]])
            X, Y = np.meshgrid(xs[ix0:ix1], ys[iy0:iy1])
            ex = X[None] - pos[b, mem, 0][:, None, None]
            ey = Y[None] - pos[b, mem, 1][:, None, None]
            d = ex * ex + ey * ey
            own[b, iy0:iy1, ix0:ix1] = mem[np.argmin(d, axis=0)]
    return own


def voronoi_moments(owner, phi_of_agent, grid, n_agents):
    """Mass ``A_i = sum phi delta`` and centroid ``C_i`` (eqs. 8-9) from an owner map.

    ``phi_of_agent(b, i) -> (ny, nx)`` is agent ``i``'s uncertainty map. Centroid NaN if
    ``A_i = 0``.
    """
    B = owner.shape[0]
    xs = (np.arange(grid.nx) + 0.5) * grid.dx
    ys = (np.arange(grid.ny) + 0.5) * grid.dy
    X, Y = np.meshgrid(xs, ys)
    mass = np.zeros((B, n_agents))
    cen = np.full((B, n_agents, 2), np.nan)
    for b in range(B):
        for i in range(n_agents):
            sel = owner[b] == i
            w = phi_of_agent(b, i)[sel]
            mass[b, i] = w.sum() * grid.cell_area
            if w.sum() > 0:
                cen[b, i] = [(w * X[sel]).sum() / w.sum(), (w * Y[sel]).sum() / w.sum()]
    return mass, cen


# ----------------------------------------------------------------------------- kinematics
def unicycle_step(pos, heading, speed, turn_rate, dt, umax, width, height, reflect):
    """Per-agent loop of the unicycle step with clipping (eq. 10) and wall mirroring."""
    new_pos = np.empty_like(pos)
    new_head = np.empty_like(heading)
    hit = np.zeros(heading.shape, dtype=bool)
    for idx in np.ndindex(heading.shape):
        u = min(max(turn_rate[idx], -umax), umax)
        psi = heading[idx] + u * dt
        x, y = pos[idx]
        nx_, ny_ = x + speed * dt * math.cos(psi), y + speed * dt * math.sin(psi)
        for _ in range(2):  # the second time only if rounding left it outside a wall
            if reflect and (nx_ < 0 or nx_ > width or ny_ < 0 or ny_ > height):
                hit[idx] = True
                if nx_ < 0 or nx_ > width:
                    psi = math.pi - psi
                if ny_ < 0 or ny_ > height:
                    psi = -psi
                nx_, ny_ = x + speed * dt * math.cos(psi), y + speed * dt * math.sin(psi)
        new_pos[idx] = (nx_, ny_)
        new_head[idx] = (psi + math.pi) % (2 * math.pi) - math.pi
    return new_pos, new_head, hit


# ----------------------------------------------------------------------------- observations
def observation(sim, b, i, K, G, speed_max):
    """Agent ``i``'s flat observation of copy ``b``, one sample at a time (docs/model.md §10).

    Window row ``r``, column ``c`` samples the point ``f = (half - r) dx`` ahead and
    ``s = (c - half) dx`` to the right of the UAV: ``(x + f cos psi + s sin psi,
    y + f sin psi - s cos psi)``, nearest cell ``(floor(py/dy), floor(px/dx))``.
    """
    g = sim.grid
    lay = sim.layout
    t = int(lay.team_of_agent[i])
    ix0, ix1, iy0, iy1 = lay.rects[t]
    Q = sim.agent_log_odds(b, i)
    x, y = sim.pos[b, i]
    psi = sim.heading[b, i]
    c, s = math.cos(psi), math.sin(psi)
    half = (K - 1) // 2
    win = np.zeros((4, K, K))
    for r in range(K):
        for col in range(K):
            f = (half - r) * g.dx
            sd = (col - half) * g.dx
            px = x + f * c + sd * s
            py = y + f * s - sd * c
            if px < 0 or py < 0:
                continue
            ix, iy = int(px / g.dx), int(py / g.dy)
            if ix >= g.nx or iy >= g.ny:
                continue
            inside = ix0 <= ix < ix1 and iy0 <= iy < iy1
            qv = Q[iy, ix]
            win[0, r, col] = math.exp(-sim.k_phi * abs(qv))
            win[1, r, col] = 1.0 / (1.0 + math.exp(qv))
            win[2, r, col] = 1.0 if inside else 0.0
    for j in range(sim.n_agents):
        if j == i or lay.team_of_agent[j] != t:
            continue
        ex, ey = sim.pos[b, j] - sim.pos[b, i]
        f = (ex * c + ey * s) / g.dx
        sd = (ex * s - ey * c) / g.dx
        r = int(math.floor(half - f + 0.5))
        col = int(math.floor(sd + half + 0.5))
        if 0 <= r < K and 0 <= col < K:
            win[3, r, col] = 1.0
    phi = np.exp(-sim.k_phi * np.abs(Q))
    coarse = np.zeros((G, G))
    cnt = np.zeros((G, G))
    w, h = ix1 - ix0, iy1 - iy0
    for iy in range(iy0, iy1):
        for ix in range(ix0, ix1):
            gy, gx = ((iy - iy0) * G) // h, ((ix - ix0) * G) // w
            coarse[gy, gx] += phi[iy, ix]
            cnt[gy, gx] += 1
    coarse = np.where(cnt > 0, coarse / np.maximum(cnt, 1), 0.0)
    state = [x / g.width, y / g.height, c, s, sim.speed / speed_max,
             (sim.n_steps - sim.k) / sim.n_steps]
    return np.concatenate([win.ravel(), coarse.ravel(), state])


# ----------------------------------------------------------------------------- difference credit
def reference_team_phi_sums(sim, prev_log_odds, without=None):
    """``(B, T)`` summed team uncertainty after re-running the step's sensing and fusion of
    ``sim`` (already stepped to ``sim.k``) from ``prev_log_odds`` with agent ``without``'s looks
    left out (its increments set to 0; it still fuses its map and its weights stay): the
    counterfactual of the difference reward, computed from scratch."""
    B, N = sim.batch, sim.n_agents
    lay = sim.layout
    ny, nx = sim.grid.ny, sim.grid.nx
    Q = prev_log_odds.copy()
    for b in range(B):
        inc = np.zeros((N, ny, nx))
        for i in range(N):
            if i == without:
                continue
            for iy, ix, z, _ in agent_looks(sim, b, i, sim.pos[b, i]):
                inc[i, iy, ix] += look_increment(z, sim.p, sim.q)
        for t in range(lay.n_teams):
            members = [i for i in range(N) if lay.team_of_agent[i] == t]
            ix0, ix1, iy0, iy1 = lay.rects[t]
            if sim.shared:
                scale = 1.0 / len(members) if sim.fusion == "consensus" else 1.0
                for i in members:
                    Q[b, 0, iy0:iy1, ix0:ix1] += scale * inc[i, iy0:iy1, ix0:ix1]
                continue
            adj = neighbours(sim.pos[b, members], sim.comm_range)
            w = consensus_weights(adj)
            new = {}
            for a, i in enumerate(members):
                if sim.fusion == "none":
                    new[i] = Q[b, i] + inc[i]
                    continue
                acc = Q[b, i].copy() if sim.fusion == "sum" else np.zeros((ny, nx))
                for c, j in enumerate(members):
                    if sim.fusion == "sum" and adj[a][c]:
                        acc = acc + inc[j]
                    elif sim.fusion == "consensus":
                        acc = acc + w[a][c] * (Q[b, j] + inc[j])
                new[i] = acc
            for i in members:
                Q[b, i, iy0:iy1, ix0:ix1] = new[i][iy0:iy1, ix0:ix1]
    team_phi = np.exp(-sim.k_phi * np.abs(team_map(sim, Q)))
    sums = np.zeros((B, lay.n_teams))
    for b in range(B):
        for t, (ix0, ix1, iy0, iy1) in enumerate(lay.rects):
            sums[b, t] = sum(team_phi[b, iy, ix] for iy in range(iy0, iy1)
                             for ix in range(ix0, ix1))
    return sums


def reference_difference_credit(sim, prev_log_odds):
    """``(B, N)`` difference reward of the step just taken, over ``Phi_O(0)``: agent ``i``'s
    team's summed uncertainty with ``i``'s looks left out minus with every look, both re-fused
    from ``prev_log_odds`` (the maps before the step) by :func:`reference_team_phi_sums`."""
    team = sim.layout.team_of_agent
    full = reference_team_phi_sums(sim, prev_log_odds)
    out = np.zeros((sim.batch, sim.n_agents))
    for i in range(sim.n_agents):
        cf = reference_team_phi_sums(sim, prev_log_odds, without=i)
        for b in range(sim.batch):
            out[b, i] = (cf[b, team[i]] - full[b, team[i]]) / sim.region_phi_sum0[b]
    return out
