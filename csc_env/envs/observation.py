"""Local probability-map observations of every UAV (docs/model.md §10), batched.

Agent ``i``'s observation is built from agent ``i``'s own fused map only:

* ``window`` ``(4, K, K)``: a ``K x K`` window of its map centred on the UAV and rotated so the
  heading points up (row 0 is furthest ahead, column ``K-1`` is to the right), sampled at the
  nearest cell every ``dx`` metres; channels uncertainty ``phi``, probability ``P``,
  inside-own-sub-area mask (0 outside the region, where ``phi`` and ``P`` are 0 too), and
  teammates' positions (1 in the window cell nearest each teammate);
* ``coarse`` ``(G, G)``: mean uncertainty of its map over its team's sub-area in ``G x G``
  blocks (world frame, row 0 at the bottom);
* ``state`` ``(6,)``: ``x/W, y/H, cos psi, sin psi, v/v_max, remaining time / t_f``;
* ``last_turn`` ``(1,)`` (with ``env.obs_last_turn``): the UAV's own turn rate of the last step,
  as flown, over ``psi_dot_max`` (0 before the first step);
* ``teammates`` ``(n, 6)`` (with ``env.obs_teammates = n``): the ``n`` nearest teammates (ties
  to the lower index), each ``present, forward, right, cos dpsi, sin dpsi, turn``: 1, its offset
  ahead and to the right of the UAV in half-window widths ``(K - 1) / 2`` cells, the cosine and
  sine of its heading less the UAV's, its last turn rate over ``psi_dot_max``; a slot without a
  teammate (a team smaller than ``n + 1``) is all zeros;
* ``evidence`` ``(1, K, K)`` (with ``env.obs_evidence``): the window's cells (as ``window``) of
  ``tanh(e / EVIDENCE_LOOKS)``, ``e = (Q - Q0) / (s l_miss)`` the team's summed look
  log-likelihood ratios at the cell in misses' worth (``s``: a look's scale on the team's map,
  ``1 / N_team`` under consensus, exact with shared maps; ``l_miss``: a miss's increment, eq. 4),
  inside the own sub-area; 0 outside it. Under consensus a team of 16 moves ``P`` by a
  sixteenth of a look, which ``window`` barely shows; this part shows the looks at full size.

The flat observation is ``concat(window.ravel(), coarse.ravel(), state, last_turn,
teammates.ravel(), evidence.ravel())``; its size depends on ``K``, ``G`` and the options only,
never on the grid, so a policy trained on a small region runs on a large one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from csc_env.config import EnvConfig
from csc_env.config.limits import OBS_TEAMMATE, env_observation_size
from csc_env.core.simulation import Simulation
from csc_env.envs.settings import ObservationSettings

__all__ = ["ObservationBuilder", "observation_builder_for", "N_WINDOW_CHANNELS",
           "N_STATE", "N_TEAMMATE", "EVIDENCE_LOOKS"]

N_WINDOW_CHANNELS = 4
_ONE32 = np.float32(1.0)
N_STATE = 6
N_TEAMMATE = OBS_TEAMMATE  # floats per teammate slot
EVIDENCE_LOOKS = 4.0  # the evidence part is tanh(misses' worth / this): 0.76 after 4 misses


@njit(cache=True, inline="always")
def _window_cell(x, y, c, s, r, col, half, dx, dy, nx, ny):
    """The cell ``(ix, iy)`` under window sample ``(r, col)`` of a UAV at ``(x, y)`` heading
    ``(c, s) = (cos psi, sin psi)``: ``half - r`` cells ahead and ``col - half`` to the right, at
    the nearest cell; ``(-1, -1)`` outside the region."""
    f = (half - r) * dx  # forward offset (m)
    sd = (col - half) * dx  # rightward offset (m)
    px = x + f * c + sd * s
    py = y + f * s - sd * c
    ix = int(px / dx)
    iy = int(py / dy)
    if px < 0.0 or py < 0.0 or ix >= nx or iy >= ny:
        return -1, -1
    return ix, iy


@njit(cache=True)
def _evidence_kernel(pos, heading, log_odds, log_odds0, map_of_agent, team_of_agent, rects,
                     dx, dy, nx, ny, K, gain, out):
    """Fill ``out (B, N, K*K)`` (float32) with each UAV's heading-up window of
    ``tanh(gain[t] (Q - Q0))`` of its own map inside its team ``t``'s sub-area, 0 elsewhere."""
    half = (K - 1) // 2
    for b in range(pos.shape[0]):
        q0 = log_odds0[b]
        for i in range(pos.shape[1]):
            o = out[b, i]
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            c = math.cos(heading[b, i])
            s = math.sin(heading[b, i])
            qa = log_odds[b, map_of_agent[i]]
            t = team_of_agent[i]
            g = gain[t]
            rx0, rx1, ry0, ry1 = rects[t, 0], rects[t, 1], rects[t, 2], rects[t, 3]
            for r in range(K):
                for col in range(K):
                    ix, iy = _window_cell(x, y, c, s, r, col, half, dx, dy, nx, ny)
                    if ix >= 0 and rx0 <= ix < rx1 and ry0 <= iy < ry1:
                        o[r * K + col] = math.tanh(g * (qa[iy, ix] - q0[iy, ix]))
                    else:
                        o[r * K + col] = 0.0


@njit(cache=True)
def _obs_kernel(pos, heading, log_odds, phi, log_odds0, phi0, map_of_agent, team_of_agent,
                members, n_members, rects, dx, dy, nx, ny, K, coarse, coarse_of_agent,
                width, height, speed_ratio, remaining, use_prob, view, out):
    """Fill ``out (B, N, size)`` (float32): rotated windows, coarse summaries, own state.

    ``phi`` is read from the maps (``exp(-k_phi |Q|)``, eq. 6, kept by the core) and ``P`` is
    ``1 / (1 + e^Q)`` per sample; or, if ``use_prob``, both from the float32 team views
    ``view (B, T, ny, nx, 2)`` kept by :func:`_refresh_views`.
    """
    nb, na = pos.shape[0], pos.shape[1]
    half = (K - 1) // 2
    kk = K * K
    G2 = coarse.shape[2] * coarse.shape[3]
    off_c = 4 * kk
    off_s = off_c + G2
    for b in range(nb):
        for i in range(na):
            o = out[b, i]
            for n in range(3 * kk, off_c):  # teammates channel; the others are all written
                o[n] = 0.0
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            c = math.cos(heading[b, i])
            s = math.sin(heading[b, i])
            m = map_of_agent[i]
            t = team_of_agent[i]
            rx0, rx1, ry0, ry1 = rects[t, 0], rects[t, 1], rects[t, 2], rects[t, 3]
            qa = log_odds[b, m]
            pa = phi[b, m]
            q0 = log_odds0[b]
            p0 = phi0[b]
            for r in range(K):
                for col in range(K):
                    n = r * K + col
                    ix, iy = _window_cell(x, y, c, s, r, col, half, dx, dy, nx, ny)
                    if ix < 0:
                        o[n] = 0.0  # outside the region: phi, P and the mask are 0
                        o[kk + n] = 0.0
                        o[2 * kk + n] = 0.0
                        continue
                    ins = rx0 <= ix < rx1 and ry0 <= iy < ry1
                    o[2 * kk + n] = 1.0 if ins else 0.0
                    if use_prob:
                        # the team's view: (phi, P) of its map inside, of the prior outside
                        o[n] = view[b, t, iy, ix, 0]
                        o[kk + n] = view[b, t, iy, ix, 1]
                    elif ins:
                        o[n] = pa[iy, ix]
                        o[kk + n] = _ONE32 / (_ONE32 + math.exp(np.float32(qa[iy, ix])))
                    else:
                        o[n] = p0[iy, ix]
                        o[kk + n] = _ONE32 / (_ONE32 + math.exp(np.float32(q0[iy, ix])))
            for mm in range(n_members[t]):
                j = members[t, mm]
                if j == i:
                    continue
                ex = pos[b, j, 0] - x
                ey = pos[b, j, 1] - y
                f = (ex * c + ey * s) / dx
                sd = (ex * s - ey * c) / dx
                r = int(math.floor(half - f + 0.5))
                col = int(math.floor(sd + half + 0.5))
                if 0 <= r < K and 0 <= col < K:
                    o[3 * kk + r * K + col] = 1.0
            cj = coarse_of_agent[i]
            n = off_c
            for gy in range(coarse.shape[2]):
                for gx in range(coarse.shape[3]):
                    o[n] = coarse[b, cj, gy, gx]
                    n += 1
            o[off_s] = x / width
            o[off_s + 1] = y / height
            o[off_s + 2] = c
            o[off_s + 3] = s
            o[off_s + 4] = speed_ratio
            o[off_s + 5] = remaining


@njit(cache=True)
def _refresh_views(log_odds, phi, q_seen, cell_team, view):
    """Update the team views ``view[b, t] = (phi, P)`` (float32) where the shared map changed.

    ``log_odds, phi (B, ny, nx)``: the shared maps; ``q_seen``: ``Q`` at the last refresh.
    Between two builds only the cells just observed change, so this costs one comparison per
    cell and one ``exp`` per changed cell; a cell belongs to the view of its own team only.
    """
    for b in range(log_odds.shape[0]):
        for iy in range(log_odds.shape[1]):
            for ix in range(log_odds.shape[2]):
                qv = log_odds[b, iy, ix]
                if qv != q_seen[b, iy, ix]:
                    q_seen[b, iy, ix] = qv
                    t = cell_team[iy, ix]
                    view[b, t, iy, ix, 0] = phi[b, iy, ix]
                    view[b, t, iy, ix, 1] = _ONE32 / (_ONE32 + math.exp(np.float32(qv)))


@njit(cache=True)
def _coarse_kernel(phi, map_idx, rect_idx, rects, bx, gys, inv_cnt, out):
    """Block means ``out (B, J, G, G)`` of ``phi[b, map_idx[j]]`` over ``rects[rect_idx[j]]``.

    Block column ``gx`` of rect ``t`` spans columns ``ix0 + bx[t, gx] <= ix < ix0 + bx[t, gx+1]``;
    ``gys[t, iy - iy0]`` is the block row of each row; ``inv_cnt[t]``: 1 / cells per block
    (0 for an empty block).
    """
    nb = phi.shape[0]
    nj = map_idx.shape[0]
    G = out.shape[2]
    acc = np.zeros((G, G))
    for b in range(nb):
        for j in range(nj):
            m = map_idx[j]
            t = rect_idx[j]
            ix0, iy0, iy1 = rects[t, 0], rects[t, 2], rects[t, 3]
            acc[:] = 0.0
            for iy in range(iy0, iy1):
                gy = gys[t, iy - iy0]
                row = phi[b, m, iy]
                for gx in range(G):
                    sacc = 0.0
                    for ix in range(ix0 + bx[t, gx], ix0 + bx[t, gx + 1]):
                        sacc += row[ix]
                    acc[gy, gx] += sacc
            for gy in range(G):
                for gx in range(G):
                    out[b, j, gy, gx] = acc[gy, gx] * inv_cnt[t, gy, gx]


class ObservationBuilder:
    """Builds the observations of all agents of all copies of a :class:`Simulation`.

    Args:
        sim: the simulation (any batch size).
        env_cfg: window size ``K`` and coarse size ``G``.
        speed_max: speed that normalises ``v`` (the upper design bound).
    """

    def __init__(self, sim: Simulation, env_cfg: EnvConfig, speed_max: float):
        self.sim = sim
        self.K = int(env_cfg.obs_window)
        self.G = int(env_cfg.obs_coarse)
        self.speed_max = float(speed_max)
        self.window_size = N_WINDOW_CHANNELS * self.K * self.K
        self.coarse_size = self.G * self.G
        self.last_turn = bool(env_cfg.obs_last_turn)
        self.n_teammates = int(env_cfg.obs_teammates)
        self.evidence = bool(env_cfg.obs_evidence)
        # evidence = tanh(gain[t] (Q - Q0)): a miss's increment, scaled as the team's map takes it
        self._evidence_gain = 1.0 / (np.asarray(sim.look_scale, np.float64) * sim.inc_miss
                                     * EVIDENCE_LOOKS)
        self.base_size = self.window_size + self.coarse_size + N_STATE
        self.size = env_observation_size(env_cfg)
        lay = sim.layout
        # each agent's teammates (lower index first), padded to at least n_teammates slots
        others = [[int(j) for j in lay.team_members[t, : lay.team_sizes[t]] if j != i]
                  for i, t in enumerate(lay.team_of_agent)]
        width = max([self.n_teammates] + [len(o) for o in others])
        self._mate_valid = np.zeros((sim.n_agents, width), dtype=bool)
        self._mate_idx = np.zeros((sim.n_agents, width), dtype=np.int64)  # 0 where not valid
        for i, o in enumerate(others):
            self._mate_valid[i, : len(o)] = True
            self._mate_idx[i, : len(o)] = o
        self.offset_unit = ((self.K - 1) // 2) * sim.grid.dx  # metres in one half-window width
        if sim.shared:
            self._map_idx = np.zeros(sim.n_teams, dtype=np.int64)
            self._rect_idx = np.arange(sim.n_teams, dtype=np.int64)
            self._coarse_of_agent = lay.team_of_agent
        else:
            self._map_idx = np.arange(sim.n_agents, dtype=np.int64)
            self._rect_idx = lay.team_of_agent.astype(np.int64)
            self._coarse_of_agent = np.arange(sim.n_agents, dtype=np.int64)
        # block index of every column / row of each team's domain, and 1 / block size
        G = self.G
        rects = lay.rects
        T = len(rects)
        w = rects[:, 1] - rects[:, 0]
        h = rects[:, 3] - rects[:, 2]
        self._bx = np.zeros((T, G + 1), dtype=np.int64)
        self._gys = np.zeros((T, int(h.max())), dtype=np.int64)
        self._inv_cnt = np.zeros((T, G, G))
        for t in range(T):
            gx = (np.arange(w[t]) * G) // w[t]
            gy = (np.arange(h[t]) * G) // h[t]
            self._bx[t] = np.searchsorted(gx, np.arange(G + 1), side="left")
            self._gys[t, : h[t]] = gy
            cnt = np.outer(np.bincount(gy, minlength=G), np.bincount(gx, minlength=G))
            self._inv_cnt[t] = np.divide(1.0, cnt, out=np.zeros((G, G)), where=cnt > 0)
        self._coarse = None
        # shared maps: float32 (phi, P) views of each team kept up to date incrementally (one
        # exp per changed cell instead of one per window sample); per-agent maps are sampled
        # directly
        self._use_prob = bool(sim.shared)
        self._prob_for = None  # the (log_odds, log_odds0) arrays the views belong to
        self._no_view = np.zeros((1, 1, 1, 1, 2), dtype=np.float32)

    def build(self, out: np.ndarray | None = None) -> np.ndarray:
        """``(B, N, size)`` float32 flat observations (written into ``out`` if given)."""
        sim, K = self.sim, self.K
        B, N = sim.batch, sim.n_agents
        shape = (B, N, self.size)
        if out is None:
            out = np.empty(shape, dtype=np.float32)
        if out.shape != shape:
            raise ValueError(f"out: expected shape {shape}, got {out.shape}")
        direct = out.dtype == np.float32 and out.flags.c_contiguous
        dst = out if direct else np.empty(shape, dtype=np.float32)
        g = sim.grid
        lay = sim.layout
        nj = len(self._map_idx)
        if self._coarse is None or self._coarse.shape[0] != B:
            self._coarse = np.empty((B, nj, self.G, self.G))
        _coarse_kernel(sim.phi, self._map_idx, self._rect_idx, lay.rects, self._bx, self._gys,
                       self._inv_cnt, self._coarse)
        if self._use_prob:
            self._refresh_views()
            view = self._view
        else:
            view = self._no_view
        _obs_kernel(sim.pos, sim.heading, sim.log_odds, sim.phi, sim.log_odds0, sim.phi0,
                    sim.map_of_agent, lay.team_of_agent, sim.team_members, lay.team_sizes,
                    lay.rects, g.dx, g.dy, g.nx, g.ny, K, self._coarse, self._coarse_of_agent,
                    g.width, g.height, sim.speed / self.speed_max,
                    (sim.n_steps - sim.k) / sim.n_steps, self._use_prob, view, dst)
        if self.size > self.base_size:
            self._fill_extras(dst[..., self.base_size:])
        if not direct:
            out[...] = dst
        return out

    def _refresh_views(self) -> None:
        sim = self.sim
        if self._prob_for is None or self._prob_for[0] is not sim.log_odds \
                or self._prob_for[1] is not sim.log_odds0:
            # new maps (a reset): every team's view starts as the prior
            self._prob_for = (sim.log_odds, sim.log_odds0)
            B, T = sim.batch, sim.n_teams
            prior = np.stack([sim.phi0, 1.0 / (1.0 + np.exp(sim.log_odds0))], axis=-1)
            self._view = np.repeat(prior[:, None].astype(np.float32), T, axis=1)
            self._q_seen = sim.log_odds0.copy()  # the shared map starts as the prior too
        _refresh_views(sim.log_odds[:, 0], sim.phi[:, 0], self._q_seen, sim.cell_team,
                       self._view)

    def _fill_extras(self, out: np.ndarray) -> None:
        """Write ``last_turn``, ``teammates`` and ``evidence`` (module docstring) into
        ``out (B, N, extra)``."""
        sim = self.sim
        umax = float(sim.cfg.uav.turn_rate_max_rad_s)
        j = 0
        if self.last_turn:
            out[..., 0] = sim.turn_rate / umax
            j = 1
        n = self.n_teammates
        if n:
            self._fill_teammates(out[..., j:j + n * N_TEAMMATE])
        if self.evidence:
            g = sim.grid
            _evidence_kernel(sim.pos, sim.heading, sim.log_odds, sim.log_odds0, sim.map_of_agent,
                             sim.layout.team_of_agent, sim.layout.rects, g.dx, g.dy, g.nx, g.ny,
                             self.K, self._evidence_gain, out[..., j + n * N_TEAMMATE:])

    def _fill_teammates(self, out: np.ndarray) -> None:
        """Write ``teammates`` (module docstring) into ``out (B, N, n * 6)``."""
        sim = self.sim
        umax = float(sim.cfg.uav.turn_rate_max_rad_s)
        n = self.n_teammates
        valid, idx = self._mate_valid, self._mate_idx
        pos, psi = sim.pos, sim.heading
        d = pos[:, idx, :] - pos[:, :, None, :]  # (B, N, M, 2): teammate minus the UAV
        dist = np.where(valid, np.hypot(d[..., 0], d[..., 1]), np.inf)
        order = np.argsort(dist, axis=2, kind="stable")[:, :, :n]  # nearest first, ties by index
        B, N = psi.shape
        bi = np.arange(B)[:, None, None]
        ai = np.arange(N)[None, :, None]
        slot_mate = idx[ai[0], order]  # (B, N, n) teammate index
        present = valid[ai[0], order]
        ex, ey = d[bi, ai, order, 0], d[bi, ai, order, 1]
        c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
        dpsi = psi[bi, slot_mate] - psi[..., None]
        feats = np.stack([np.ones_like(ex), (ex * c + ey * s) / self.offset_unit,
                          (ex * s - ey * c) / self.offset_unit, np.cos(dpsi), np.sin(dpsi),
                          sim.turn_rate[bi, slot_mate] / umax], axis=-1)
        feats *= present[..., None]
        out[...] = feats.reshape(B, N, n * N_TEAMMATE)

    def split(self, flat: np.ndarray) -> dict:
        """Views of a flat observation ``(..., size)`` as the ``Dict`` parts."""
        lead = flat.shape[:-1]
        w, c = self.window_size, self.coarse_size
        parts = {
            "window": flat[..., :w].reshape(*lead, N_WINDOW_CHANNELS, self.K, self.K),
            "coarse": flat[..., w:w + c].reshape(*lead, 1, self.G, self.G),
            "state": flat[..., w + c:self.base_size],
        }
        j = self.base_size
        if self.last_turn:
            parts["last_turn"] = flat[..., j:j + 1]
            j += 1
        if self.n_teammates:
            m = self.n_teammates * N_TEAMMATE
            parts["teammates"] = flat[..., j:j + m].reshape(*lead, self.n_teammates, N_TEAMMATE)
            j += m
        if self.evidence:
            parts["evidence"] = flat[..., j:].reshape(*lead, 1, self.K, self.K)
        return parts


def observation_builder_for(sim: Simulation, settings=None):
    """The observation builder for a simulation.

    ``settings``: an :class:`ObservationSettings` (default: the config's own).
    """

    settings = settings or ObservationSettings.of_config(sim.cfg)
    return ObservationBuilder(sim, settings.env, speed_max=settings.speed_max)
