"""The one simulation core: B copies of a mission stepped together.

Every front end (the PettingZoo env, the scripted mission runner, the NSGA-II problem, the RL
vector adapter) drives :class:`Simulation`; none re-implements a step.

Step order (docs/model.md §3), every ``dt``: the caller computes controls from the current maps;
``psi += u dt`` (clipped, eq. 10); move with the new heading; sense (eq. 1, 4); fuse (eq. 5);
update the uncertainty (eq. 6). There is no observation at ``t = 0``.

Map storage:
  * shared (fusion ``consensus`` or ``sum`` with unlimited range, the paper's setting): every
    member of a team holds the same map and teams own disjoint sub-areas, so one map per copy,
    ``log_odds (B, 1, ny, nx)``, holds every team's map on its own sub-area;
  * per agent (finite range, or fusion ``none``): ``log_odds (B, N, ny, nx)``, one map per agent,
    fused with the general ``(N_t x N_t) @ (N_t x cells)`` consensus product.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from csc_env.config import CSCConfig, DesignConfig
from csc_env.core._jit import announce_compile
from csc_env.core.kinematics import unicycle_step
from csc_env.core.layout import Layout, make_layout
from csc_env.core.models import (
    consensus_weights,
    log_odds_from_prob,
    look_increments,
    neighbour_graph,
    prob_from_log_odds,
    uncertainty,
)
from csc_env.core.sensing import look_credit, sense_per_agent, sense_shared
from csc_env.core.voronoi import voronoi_mass_centroid, voronoi_owner
from csc_env.core.world import Grid, World, make_world

__all__ = ["Simulation", "MissionMetrics", "sensor_key", "episode_seeds", "STREAM_SEED_FLOOR"]

#: World seeds drawn by :func:`episode_seeds` are never below this, so explicit seeds below it
#: (the evaluation worlds, e.g. 0..29) are never flown in training.
STREAM_SEED_FLOOR = 2**31


def sensor_key(seed: int) -> np.uint64:
    """The 64-bit key of the counter-based sensor generator for a sensor seed."""
    return np.random.SeedSequence([int(seed), 0x5E4502]).generate_state(1, dtype=np.uint64)[0]


def episode_seeds(stream_seed: int, episode: int, copy: int = 0) -> tuple[int, int]:
    """World and sensor seeds of episode ``episode`` of copy ``copy`` of a seeded stream.

    Used by the env (``reset(seed=s)`` starts stream ``s``; later resets advance ``episode``) and
    by the batched RL adapter (copy ``c`` of a vector env seeded ``s``), so copy 0 of an adapter
    seeded ``s`` flies the same worlds as an env reset with ``seed=s``. World seeds are in
    ``[2**31, 2**32)``: explicit seeds below :data:`STREAM_SEED_FLOOR` stay held out.
    """
    w, z = np.random.SeedSequence([int(stream_seed), int(copy), int(episode)]).generate_state(2)
    return int(w) | STREAM_SEED_FLOOR, int(z)


@dataclass
class MissionMetrics:
    """The paper's metrics of one mission (Tables 1 and 3, docs/model.md §6 and §8).

    Attributes:
        f1: number of agents ``sum N_Si``.
        f2: fraction of the region's initial uncertainty removed, ``sum_i q_Si``.
        q: ``(T,)`` ``q_Si = (1 - phibar_Si(t_f)/phibar_Si(0)) Phi_Si(0)/Phi_O(0)``.
        ratio: ``(T,)`` ``phibar_Si(t_f) / phibar_Si(0)``.
        g1: ``mean_i ratio_i - 0.5`` (feasible ``<= 0``).
        g2: ``0.6 - detected_sighting / N_T`` (feasible ``<= 0``).
        detected_sighting: targets seen with ``Z = 1`` by their team.
        detected_belief: targets whose team map has ``P >= p_detect`` at ``t_f``.
        false_belief: non-target cells with ``P >= p_detect`` at ``t_f``.
        n_targets: ``N_T``.
        first_detection_s: ``(N_T,)`` time of the first sighting (s), NaN if never.
        mean_uncertainty: ``(K + 1, T)`` ``phibar_Si(k)``, if recorded.
        reflections: total wall reflections.
    """

    f1: int
    f2: float
    q: np.ndarray
    ratio: np.ndarray
    g1: float
    g2: float
    detected_sighting: int
    detected_belief: int
    false_belief: int
    n_targets: int
    first_detection_s: np.ndarray
    mean_uncertainty: Optional[np.ndarray]
    reflections: int

    @property
    def feasible(self) -> bool:
        return self.g1 <= 0 and self.g2 <= 0

    def as_dict(self) -> dict:
        """JSON-friendly dict."""
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                out[k] = [None if (isinstance(x, float) and np.isnan(x)) else x for x in v.tolist()] \
                    if v.ndim == 1 else v.tolist()
            elif isinstance(v, (np.integer,)):
                out[k] = int(v)
            elif isinstance(v, (np.floating,)):
                out[k] = float(v)
            else:
                out[k] = v
        out["feasible"] = self.feasible
        return out


class Simulation:
    """``B`` copies of one mission layout, each with its own world and sensor seed.

    Args:
        cfg: validated config.
        batch: number of copies ``B``.
        design: design vector (defaults to ``cfg.mission.design``).
        segregated: defaults to ``cfg.mission.segregated``.
        record: keep the per-team mean uncertainty of every step (for plots and metrics).

    Attributes (after :meth:`reset`):
        pos ``(B, N, 2)``, heading ``(B, N)``, log_odds ``(B, M, ny, nx)``,
        phi ``(B, M, ny, nx)``, team_phi_sum ``(B, T)``, first_sight ``(B, N_T)`` (step of the
        first ``Z = 1`` on each target, -1 if none), looks ``(B, N)`` (cells each agent observed
        in the last step), turn_rate ``(B, N)`` (the last step's turn rates as flown, clipped;
        0 before the first step), reflections ``(B, N)``, k (steps done).
    """

    def __init__(self, cfg: CSCConfig, batch: int = 1, design: Optional[DesignConfig] = None,
                 segregated: Optional[bool] = None, record: bool = True):
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.cfg = cfg
        self.batch = int(batch)
        self.grid = Grid.from_config(cfg)
        design = cfg.mission.design if design is None else design
        segregated = cfg.mission.segregated if segregated is None else bool(segregated)
        self.layout: Layout = make_layout(self.grid, design, segregated)
        self.record = record
        self.n_agents = self.layout.n_agents
        self.n_teams = self.layout.n_teams
        self.n_steps = cfg.mission.n_steps
        self.dt = float(cfg.mission.dt_s)
        self.speed = float(self.layout.speed)
        self.footprint_radius = float(cfg.uav.footprint_radius_m)
        self.k_phi = float(cfg.uncertainty.k_phi)
        self.p = float(cfg.sensor.p_detect)
        self.q = float(cfg.sensor.p_false_alarm)
        self.inc_hit, self.inc_miss = look_increments(self.p, self.q)
        self.fusion = cfg.fusion.mode
        self.comm_range = cfg.fusion.comm_range_m
        self.shared = self.comm_range is None and self.fusion in ("consensus", "sum")
        self.n_maps = 1 if self.shared else self.n_agents
        self.map_of_agent = (np.zeros(self.n_agents, dtype=np.int64) if self.shared
                             else np.arange(self.n_agents, dtype=np.int64))
        lay = self.layout
        self.team_members = lay.team_members
        rects = lay.rects
        self.team_cells = (rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])
        self.cell_team = lay.cell_team(self.grid)
        # each agent's own domain in metres: [x0, y0] .. [x1, y1]
        r = rects[lay.team_of_agent].astype(np.float64)
        self._own_lo = np.stack([r[:, 0] * self.grid.dx, r[:, 2] * self.grid.dy], axis=-1)
        self._own_hi = np.stack([r[:, 1] * self.grid.dx, r[:, 3] * self.grid.dy], axis=-1)
        self._umax = float(cfg.uav.turn_rate_max_rad_s)
        self._reflect = cfg.uav.boundary == "reflect"
        if self.fusion == "consensus":
            self._scale = 1.0 / lay.team_sizes.astype(np.float64)
        else:
            self._scale = np.ones(self.n_teams)
        self.worlds: list[World] = []
        self.k = 0
        self._kernels_ready = False  # first step / voronoi_moments: say if they must compile

    @property
    def look_scale(self) -> np.ndarray:
        """``(T,)`` the factor on one look's log-likelihood ratio as its team's map takes it:
        ``1 / N_team`` under consensus (every member in range), 1 otherwise."""
        return self._scale

    def _announce_compile(self) -> None:
        if not self._kernels_ready:
            announce_compile(self.kernels())  # one line on stderr if numba must compile
            self._kernels_ready = True

    def kernels(self) -> list:
        """The compiled kernels a mission of this simulation runs (:meth:`step` and
        :meth:`voronoi_moments`)."""
        return [unicycle_step, sense_shared if self.shared else sense_per_agent,
                voronoi_mass_centroid]

    # ------------------------------------------------------------------ reset
    def reset(self, world_seeds: Optional[Sequence[int]] = None,
              sensor_seeds: Optional[Sequence[int]] = None,
              worlds: Optional[Sequence[World]] = None) -> None:
        """Start all copies at ``t = 0``: new worlds (or given ones), sensor seeds, starts.

        Seeds default to ``cfg.world_seed + b`` and ``cfg.sensor_seed + b`` for copy ``b``.
        """
        B, g = self.batch, self.grid
        if worlds is None:
            if world_seeds is None:
                world_seeds = [self.cfg.world_seed + b for b in range(B)]
            world_seeds = list(world_seeds)
            if len(world_seeds) != B:
                raise ValueError(f"world_seeds: expected {B} seeds, got {len(world_seeds)}")
            worlds = [make_world(self.cfg, s) for s in world_seeds]
        worlds = list(worlds)
        if len(worlds) != B:
            raise ValueError(f"worlds: expected {B} worlds, got {len(worlds)}")
        if sensor_seeds is None:
            sensor_seeds = [self.cfg.sensor_seed + b for b in range(B)]
        sensor_seeds = list(sensor_seeds)
        if len(sensor_seeds) != B:
            raise ValueError(f"sensor_seeds: expected {B} seeds, got {len(sensor_seeds)}")
        self.worlds = worlds
        self.world_seeds = [w.seed for w in worlds]
        self.sensor_seeds = [int(s) for s in sensor_seeds]
        self.keys = np.array([sensor_key(s) for s in sensor_seeds], dtype=np.uint64)

        n_t = max(w.n_targets for w in worlds)
        self.n_targets = np.array([w.n_targets for w in worlds], dtype=np.int64)
        self.target_id = -np.ones((B, g.ny, g.nx), dtype=np.int64)
        self.targets = -np.ones((B, n_t, 2), dtype=np.int64)
        for b, w in enumerate(worlds):
            if w.n_targets:
                self.target_id[b, w.targets[:, 0], w.targets[:, 1]] = np.arange(w.n_targets)
                self.targets[b, : w.n_targets] = w.targets
        self.first_sight = -np.ones((B, n_t), dtype=np.int64)

        prior = np.stack([w.prior for w in worlds])
        self.log_odds0 = log_odds_from_prob(prior)  # (B, ny, nx)
        self.phi0 = uncertainty(self.log_odds0, self.k_phi)
        self.log_odds = np.repeat(self.log_odds0[:, None], self.n_maps, axis=1)
        self.phi = np.repeat(self.phi0[:, None], self.n_maps, axis=1)
        self.team_phi_sum0 = self._team_sums(self.phi0)
        self.team_phi_sum = self.team_phi_sum0.copy()
        self.region_phi_sum0 = self.phi0.reshape(B, -1).sum(axis=1)

        lay = self.layout
        self.pos = np.repeat(lay.start_pos[None], B, axis=0).copy()
        self.heading = np.repeat(lay.start_heading[None], B, axis=0).copy()
        self.reflections = np.zeros((B, self.n_agents), dtype=np.int64)
        self.looks = np.zeros((B, self.n_agents), dtype=np.int64)
        self.turn_rate = np.zeros((B, self.n_agents))
        self.k = 0
        self.history = [self.team_phi_sum0 / self.team_cells] if self.record else None
        if not self.shared:
            self._increments = np.zeros((B, self.n_agents, g.ny, g.nx))

    def _team_sums(self, phi: np.ndarray) -> np.ndarray:
        """``(B, T)`` sum of a ``(B, ny, nx)`` map over each team's domain."""
        out = np.empty((phi.shape[0], self.n_teams))
        for t, (ix0, ix1, iy0, iy1) in enumerate(self.layout.rects):
            out[:, t] = phi[:, iy0:iy1, ix0:ix1].sum(axis=(1, 2))
        return out

    # ------------------------------------------------------------------ step
    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def step(self, turn_rates: np.ndarray) -> np.ndarray:
        """Advance every copy by ``dt``.

        Args:
            turn_rates: ``(B, N)`` commanded turn rates (rad/s), clipped to
                ``[-psi_dot_max, psi_dot_max]`` (eq. 10).

        Returns:
            ``(B, N)`` bool, the agents whose heading was mirrored off a wall this step.
        """
        self._announce_compile()
        u = np.asarray(turn_rates, dtype=np.float64)
        if u.shape != (self.batch, self.n_agents):
            raise ValueError(f"turn_rates: expected shape {(self.batch, self.n_agents)}, got {u.shape}")
        g = self.grid
        # new arrays every step (callers may hold the previous ones); compiled twin of
        # models.unicycle_step, which also counts non-finite turn rates (state untouched then)
        pos = np.empty_like(self.pos)
        heading = np.empty_like(self.heading)
        reflected = np.empty(heading.shape, dtype=bool)
        if unicycle_step(self.pos, self.heading, self.speed, u, self.dt, self._umax,
                           g.width, g.height, self._reflect, pos, heading, reflected):
            b, i = np.argwhere(~np.isfinite(u))[0]
            raise ValueError(f"turn_rates: non-finite value {u[b, i]} for agent {i} of copy {b}")
        if self.done:
            raise RuntimeError(f"mission is over ({self.n_steps} steps); call reset()")
        self.pos, self.heading = pos, heading
        self.turn_rate = np.clip(u, -self._umax, self._umax)  # as flown (eq. 10)
        self.reflections += reflected
        self.k += 1
        r2 = self.footprint_radius ** 2
        lay = self.layout
        if self.shared:
            sense_shared(self.k, self.keys, self.pos, lay.team_of_agent, lay.rects,
                         g.dx, g.dy, r2, self.target_id, self.p, self.q,
                         self.inc_hit, self.inc_miss, self._scale, self.k_phi,
                         self.log_odds[:, 0], self.phi[:, 0], self.team_phi_sum,
                         self.first_sight, self.looks)
        else:
            self._step_per_agent(r2)
        if self.record:
            self.history.append(self.team_phi_sum / self.team_cells)
        return reflected

    def _step_per_agent(self, r2: float) -> None:
        g, lay = self.grid, self.layout
        inc = self._increments  # zero on entry: each team's slab is cleared after use below
        sense_per_agent(self.k, self.keys, self.pos, lay.team_of_agent, lay.rects,
                        g.dx, g.dy, r2, self.target_id, self.p, self.q,
                        self.inc_hit, self.inc_miss, inc, self.first_sight, self.looks)
        for t, (ix0, ix1, iy0, iy1) in enumerate(lay.rects):
            idx = self.team_members[t][self.team_members[t] >= 0]
            n = len(idx)
            for b in range(self.batch):
                v = inc[b, idx, iy0:iy1, ix0:ix1].reshape(n, -1)  # a copy (fancy index)
                inc[b, idx, iy0:iy1, ix0:ix1] = 0.0  # looks land in own sub-areas only
                qmap = self.log_odds[b, idx, iy0:iy1, ix0:ix1].reshape(n, -1)
                if self.fusion == "none":
                    new = qmap + v
                else:
                    adj = neighbour_graph(self.pos[b, idx], self.comm_range)
                    if self.fusion == "sum":
                        new = qmap + adj.astype(np.float64) @ v
                    else:
                        new = consensus_weights(adj) @ (qmap + v)
                new = new.reshape(n, iy1 - iy0, ix1 - ix0)
                self.log_odds[b, idx, iy0:iy1, ix0:ix1] = new
                # maps change only on the team's own sub-area (elsewhere they stay the prior)
                self.phi[b, idx, iy0:iy1, ix0:ix1] = uncertainty(new, self.k_phi)
        self.team_phi_sum[...] = self._team_sums(uncertainty(self.team_log_odds(), self.k_phi))

    def look_weights(self) -> np.ndarray:
        """``(B, N)`` ``a_i``: the weight of agent ``i``'s look increment ``v_i`` in its team's
        map after the step just taken (eq. 5, at the positions sensed from).

        The team map is the mean of its ``n`` members' maps, ``Q_team = (1/n) sum_j Q_j``, and
        each ``Q_j`` takes ``v_i`` with the fusion weight ``F_ji``, so ``a_i = (1/n) sum_j F_ji``:

        * consensus, ``F = W`` (eq. 5): ``a_i = (1/n) sum_j w_ji``; ``1/n`` when every member
          is in range (the shared map's ``Q_team += (1/n) sum_j v_j``) and whenever ``W`` is
          symmetric (its columns then sum to 1 like its rows);
        * sum, ``F`` = the adjacency with self: ``a_i = n_i / n``, ``n_i`` the neighbours of
          ``i`` including itself (1 with unlimited range);
        * none, ``F = I``: ``a_i = 1/n``.
        """
        lay = self.layout
        team = lay.team_of_agent
        if self.shared:
            return np.repeat(self._scale[team][None], self.batch, axis=0)
        out = np.empty((self.batch, self.n_agents))
        for t in range(self.n_teams):
            idx = self.team_members[t][self.team_members[t] >= 0]
            n = len(idx)
            for b in range(self.batch):
                if self.fusion == "none":
                    out[b, idx] = 1.0 / n
                    continue
                adj = neighbour_graph(self.pos[b, idx], self.comm_range)
                f = adj.astype(np.float64) if self.fusion == "sum" else consensus_weights(adj)
                out[b, idx] = f.sum(axis=0) / n
        return out

    def difference_credit(self) -> np.ndarray:
        """``(B, N)`` each agent's difference credit of the step just taken (``k >= 1``).

        ``D_i = Phi_team(i)^{-i} - Phi_team(i)``: the summed uncertainty of agent ``i``'s team
        over its sub-area had ``i``'s looks of this step been absent (every other look, and every
        earlier look, kept), minus the actual one. Equivalently the team's drop this step minus
        the drop without ``i``'s look (Tumer and Agogino's difference reward). Only the cells of
        ``i``'s footprint differ, by ``a_i v_i`` (:meth:`look_weights`), so the kernel
        (:func:`~csc_env.core.sensing.look_credit`) walks the footprint once.
        """
        if self.k < 1:
            raise RuntimeError("difference_credit: no step taken since reset()")
        announce_compile([look_credit])
        g, lay = self.grid, self.layout
        out = np.empty((self.batch, self.n_agents))
        look_credit(self.k, self.keys, self.pos, lay.team_of_agent, lay.rects, g.dx, g.dy,
                    self.footprint_radius ** 2, self.target_id, self.p, self.q,
                    self.inc_hit, self.inc_miss, self.look_weights(), self.k_phi,
                    np.ascontiguousarray(self.team_log_odds()), out)
        return out

    # ------------------------------------------------------------------ views
    def team_log_odds(self, copies: slice = slice(None)) -> np.ndarray:
        """``(B, ny, nx)`` each team's map on its own domain: the mean of its agents' ``Q`` (of
        the ``copies`` asked for, all by default).

        With shared maps this is the map itself.
        """
        if self.shared:
            return self.log_odds[copies, 0]
        out = self.log_odds0[copies].copy()
        for t, (ix0, ix1, iy0, iy1) in enumerate(self.layout.rects):
            idx = self.team_members[t][self.team_members[t] >= 0]
            out[:, iy0:iy1, ix0:ix1] = self.log_odds[copies, idx, iy0:iy1, ix0:ix1].mean(axis=1)
        return out

    def team_uncertainty(self, copies: slice = slice(None)) -> np.ndarray:
        """``(B, ny, nx)`` uncertainty of each team's map on its own domain (of ``copies``)."""
        if self.shared:
            return self.phi[copies, 0]
        return uncertainty(self.team_log_odds(copies), self.k_phi)

    def agent_log_odds(self, b: int, i: int) -> np.ndarray:
        """``(ny, nx)`` agent ``i``'s own map in copy ``b`` (its prior outside its domain)."""
        if not self.shared:
            return self.log_odds[b, i]
        t = self.layout.team_of_agent[i]
        ix0, ix1, iy0, iy1 = self.layout.rects[t]
        out = self.log_odds0[b].copy()
        out[iy0:iy1, ix0:ix1] = self.log_odds[b, 0, iy0:iy1, ix0:ix1]
        return out

    def voronoi_moments(self):
        """Voronoi mass and centroid of every agent (eqs. 8-9) from its own map.

        Returns:
            ``(mass (B, N), centroid (B, N, 2))``: ``A_i = sum_{V_i} phi delta`` and
            ``C_i = (1/A_i) sum_{V_i} mu_c phi delta``; the centroid is NaN where ``A_i = 0``.
        """
        self._announce_compile()
        B, N = self.batch, self.n_agents
        mass = np.empty((B, N))
        centroid = np.empty((B, N, 2))
        lay = self.layout
        voronoi_mass_centroid(self.pos, self.phi, self.map_of_agent, self.team_members,
                              lay.team_sizes, lay.rects, self.grid.dx, self.grid.dy,
                              mass, centroid)
        return mass, centroid

    def voronoi_owner(self) -> np.ndarray:
        """``(B, ny, nx)`` int: the agent whose Voronoi cell (within its team's sub-area) each
        cell is in; nearest agent of the cell's team, ties to the lower agent index."""
        announce_compile([voronoi_owner])
        lay = self.layout
        owner = -np.ones((self.batch, self.grid.ny, self.grid.nx), dtype=np.int64)
        voronoi_owner(self.pos, self.team_members, lay.team_sizes, lay.rects,
                      self.grid.dx, self.grid.dy, owner)
        return owner

    def inside_own_area(self) -> np.ndarray:
        """``(B, N)`` bool: the agent is inside its own team's domain."""
        pos = self.pos
        return ((pos >= self._own_lo) & (pos <= self._own_hi)).all(axis=-1)

    # ------------------------------------------------------------------ metrics
    def removed(self) -> np.ndarray:
        """``(B, T)`` each team's ``q_Si`` at the current step, every copy at once: the fraction
        of the region's initial uncertainty its team removed from its sub-area. Summed over the
        teams it is the copy's ``f2`` (:meth:`metrics`)."""
        return self._ratio_and_removed(self.team_uncertainty(), slice(None))[1]

    def _ratio_and_removed(self, phi_team: np.ndarray, copies: slice) -> "tuple[np.ndarray, np.ndarray]":
        """``(phibar ratio, q_Si)``, each ``(len(copies), T)``, of the team uncertainty maps
        ``phi_team`` of those copies (the ratio has the same cell count above and below)."""
        sums0 = self.team_phi_sum0[copies]
        ratio = self._team_sums(phi_team) / sums0
        return ratio, (1.0 - ratio) * sums0 / self.region_phi_sum0[copies, None]

    def metrics(self, b: int = 0) -> MissionMetrics:
        """The paper's metrics of copy ``b`` at the current step (normally ``t_f``)."""
        cfg = self.cfg
        one = slice(b, b + 1)  # this copy only: metrics of every copy cost B maps, not B^2
        qmap = self.team_log_odds(one)
        phi_team = self.phi[one, 0] if self.shared else uncertainty(qmap, self.k_phi)
        ratio, q = (a[0] for a in self._ratio_and_removed(phi_team, one))
        n_t = int(self.n_targets[b])
        fs = self.first_sight[b, :n_t]
        sighted = int((fs >= 0).sum())
        frac = sighted / n_t if n_t else 1.0
        thr = float(np.log(1.0 / cfg.uncertainty.p_detect_belief - 1.0))
        believed = qmap[0] <= thr
        tmask = self.target_id[b] >= 0
        hist = np.array(self.history)[:, b] if self.record else None
        return MissionMetrics(
            f1=self.n_agents,
            f2=float(q.sum()),
            q=q,
            ratio=ratio,
            g1=float(ratio.mean() - cfg.mission.g1_limit),
            g2=float(cfg.mission.g2_detected_fraction - frac),
            detected_sighting=sighted,
            detected_belief=int((believed & tmask).sum()),
            false_belief=int((believed & ~tmask).sum()),
            n_targets=n_t,
            first_detection_s=np.where(fs >= 0, fs * self.dt, np.nan),
            mean_uncertainty=hist,
            reflections=int(self.reflections[b].sum()),
        )

    def team_probability(self) -> np.ndarray:
        """``(B, ny, nx)`` each team's fused ``P`` on its own domain."""
        return prob_from_log_odds(self.team_log_odds())
