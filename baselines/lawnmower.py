"""Boustrophedon ("lawnmower") sweep of each team's own sub-area: the classic coverage baseline.

The paper does not compare against it; it is here to show what a plain pre-planned sweep does
on the same missions. The plan is made once per mission from the layout (the team's domain, its
agents' start points, the footprint radius ``R_s``, the speed ``v`` and ``psi_dot_max``):

* **strips**: each team's domain is cut into ``n`` equal strips, one per agent, perpendicular
  to the direction along which the team's start points are spread (a team that starts on the
  bottom edge gets vertical strips, so each agent's strip lies straight ahead of it); agents are
  matched to strips by a minimum-total-distance assignment (Hungarian, ``scipy``);
* **tracks**: a strip of width ``w`` holds ``m = ceil(w / (2 R_s))`` parallel tracks, evenly
  spaced (spacing ``w / m <= 2 R_s``, so neighbouring footprints touch or overlap), running the
  length of the strip inset by ``min(R_s, L / 2)`` at both ends; the agent flies them in order,
  alternating direction, starting with the track nearest its start and flying away from its
  start edge; after the last track it sweeps back (the last track again, the other way);
* **guidance**: carrot chasing on the current track: the aim point lies a look-ahead distance
  ``L_a = max(r_turn, v dt)`` ahead of the agent's projection on the track, with
  ``r_turn = v / psi_dot_max`` the minimum turn radius; the command is
  ``u = clip(wrap(atan2(aim - mu_i) - psi_i) / dt, -psi_dot_max, psi_dot_max)``. A leg ends when
  the agent's along-track coordinate passes the track's end. When the aim point lies more than
  ``~143 deg`` off the heading (a turn-around), the agent turns toward the inside of its domain,
  so U-turns at the domain's edge bend inward.

Turns are therefore limited to ``psi_dot_max`` (radius ``v / psi_dot_max``), and an agent strays
from its domain by at most about one turn radius during a turn. The policy uses the core's state
(positions and headings) and the layout only; it ignores the maps.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from scipy.optimize import linear_sum_assignment

from csc_env.core.models import wrap_angle
from csc_env.core.simulation import Simulation
from csc_env.policy import Policy

__all__ = ["LawnmowerPolicy", "SweepPlan", "plan_sweep"]

# Heading errors beyond this are turn-arounds: turn toward the domain's inside, not by sign.
_TURNAROUND_RAD = 2.5


class SweepPlan:
    """Per-agent sweep geometry of one layout (all arrays ``(N, ...)``).

    Attributes:
        origin: ``(N, 2)`` corner of the agent's strip on its start side (m).
        along: ``(N, 2)`` unit vector along the tracks, pointing away from the start edge.
        across: ``(N, 2)`` unit vector across the tracks, from the first track to the others.
        length: ``(N,)`` strip length along the tracks (m).
        inset: ``(N,)`` track ends' distance from the strip's ends (m).
        offset0: ``(N,)`` across-track offset of the first track from ``origin`` (m).
        spacing: ``(N,)`` distance between neighbouring tracks (m).
        n_tracks: ``(N,)`` int, tracks in the strip.
        domain_centre: ``(N, 2)`` centre of the agent's team domain (m).
        strip_rect: ``(N, 4)`` the strip ``[x0, x1, y0, y1]`` (m).
    """

    def __init__(self, **arrays):
        for k, v in arrays.items():
            setattr(self, k, v)

    def track_ends(self, leg: np.ndarray):
        """Start and end points ``(..., N, 2)`` of leg number ``leg`` ``(..., N)`` of every agent.

        Legs run over the tracks ``0, 1, ..., m-1, m-1, ..., 0, 0, 1, ...``, alternating
        direction; even legs fly along ``along``.
        """
        m = self.n_tracks
        p = leg % (2 * m)
        idx = np.where(p < m, p, 2 * m - 1 - p)
        c = self.offset0 + idx * self.spacing
        base = self.origin + c[..., None] * self.across
        a = base + self.inset[..., None] * self.along
        b = base + (self.length - self.inset)[..., None] * self.along
        fwd = (leg % 2 == 0)[..., None]
        return np.where(fwd, a, b), np.where(fwd, b, a)


def plan_sweep(sim: Simulation) -> SweepPlan:
    """The sweep plan of ``sim``'s layout (see the module docstring)."""

    lay, g = sim.layout, sim.grid
    n = sim.n_agents
    r_s = sim.footprint_radius
    out = {k: np.zeros((n, 2)) for k in ("origin", "along", "across", "domain_centre")}
    for k in ("length", "inset", "offset0", "spacing"):
        out[k] = np.zeros(n)
    out["n_tracks"] = np.ones(n, dtype=np.int64)
    out["strip_rect"] = np.zeros((n, 4))
    for t in range(lay.n_teams):
        idx = lay.team_members[t][lay.team_members[t] >= 0]
        ix0, ix1, iy0, iy1 = lay.rects[t]
        x0, x1, y0, y1 = ix0 * g.dx, ix1 * g.dx, iy0 * g.dy, iy1 * g.dy
        starts = lay.start_pos[idx]
        k = len(idx)
        # strips perpendicular to the spread of the start points: tracks run "into" the domain
        vertical = np.ptp(starts[:, 0]) >= np.ptp(starts[:, 1])
        if vertical:   # strips side by side in x, tracks along y
            w = (x1 - x0) / k
            rects = np.array([[x0 + j * w, x0 + (j + 1) * w, y0, y1] for j in range(k)])
            length = y1 - y0
        else:          # strips stacked in y, tracks along x
            w = (y1 - y0) / k
            rects = np.array([[x0, x1, y0 + j * w, y0 + (j + 1) * w] for j in range(k)])
            length = x1 - x0
        m = max(1, int(math.ceil(w / (2.0 * r_s) - 1e-9)))
        spacing = w / m
        inset = min(r_s, 0.5 * length)
        centres = np.stack([(rects[:, 0] + rects[:, 1]) / 2, (rects[:, 2] + rects[:, 3]) / 2], 1)
        cost = np.hypot(*(starts[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols):
            i = idx[r]
            sx0, sx1, sy0, sy1 = rects[c]
            s = lay.start_pos[i]
            if vertical:
                from_low = abs(s[1] - sy0) <= abs(s[1] - sy1)   # start nearer the bottom
                from_left = abs(s[0] - sx0) <= abs(s[0] - sx1)
                ox = sx0 if from_left else sx1
                oy = sy0 if from_low else sy1
                along = (0.0, 1.0 if from_low else -1.0)
                across = (1.0 if from_left else -1.0, 0.0)
            else:
                from_left = abs(s[0] - sx0) <= abs(s[0] - sx1)
                from_low = abs(s[1] - sy0) <= abs(s[1] - sy1)
                ox = sx0 if from_left else sx1
                oy = sy0 if from_low else sy1
                along = (1.0 if from_left else -1.0, 0.0)
                across = (0.0, 1.0 if from_low else -1.0)
            out["origin"][i] = (ox, oy)
            out["along"][i] = along
            out["across"][i] = across
            out["length"][i] = length
            out["inset"][i] = inset
            out["offset0"][i] = 0.5 * spacing
            out["spacing"][i] = spacing
            out["n_tracks"][i] = m
            out["domain_centre"][i] = ((x0 + x1) / 2, (y0 + y1) / 2)
            out["strip_rect"][i] = rects[c]
    return SweepPlan(**out)


class LawnmowerPolicy(Policy):
    """Boustrophedon sweep of each agent's strip of its team's sub-area (module docstring).

    Args:
        lookahead_m: carrot-chasing look-ahead; default ``max(v / psi_dot_max, v dt)``.
    """

    name = "lawnmower"
    uses_observations = False

    def __init__(self, lookahead_m: Optional[float] = None):
        if lookahead_m is not None and not lookahead_m > 0:
            raise ValueError(f"lookahead_m must be > 0, got {lookahead_m}")
        self.lookahead_m = lookahead_m
        self.plan: Optional[SweepPlan] = None
        self.leg: Optional[np.ndarray] = None

    @staticmethod
    def turn_radius(sim: Simulation) -> float:
        """Minimum turn radius ``v / psi_dot_max`` (m)."""
        return sim.speed / sim.cfg.uav.turn_rate_max_rad_s

    def reset(self, sim: Simulation, seed: Optional[int] = None) -> None:
        self.plan = plan_sweep(sim)
        self.leg = np.zeros((sim.batch, sim.n_agents), dtype=np.int64)
        self._la = (self.lookahead_m if self.lookahead_m is not None
                    else max(self.turn_radius(sim), sim.speed * sim.dt))

    def act(self, sim: Simulation, obs: Optional[np.ndarray] = None) -> np.ndarray:
        if self.plan is None or self.leg is None or self.leg.shape != (sim.batch, sim.n_agents):
            raise RuntimeError("LawnmowerPolicy.act called before reset(sim)")
        pos, psi = sim.pos, sim.heading
        a, b = self.plan.track_ends(self.leg)
        seg = b - a
        seg_len = np.hypot(seg[..., 0], seg[..., 1])
        e = seg / np.maximum(seg_len, 1e-12)[..., None]
        s = ((pos - a) * e).sum(-1)
        done = s >= seg_len
        if done.any():  # leg finished: next track (or the same one back)
            self.leg = self.leg + done
            a, b = self.plan.track_ends(self.leg)
            seg = b - a
            seg_len = np.hypot(seg[..., 0], seg[..., 1])
            e = seg / np.maximum(seg_len, 1e-12)[..., None]
            s = ((pos - a) * e).sum(-1)
        aim = a + np.clip(s + self._la, 0.0, None)[..., None] * e
        d = aim - pos
        err = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - psi)
        # turn-around: bend toward the inside of the domain (sign of heading x to-centre)
        c = self.plan.domain_centre - pos
        cross = np.cos(psi) * c[..., 1] - np.sin(psi) * c[..., 0]
        inward = np.where(cross >= 0, 1.0, -1.0)
        big = np.abs(err) > _TURNAROUND_RAD
        err = np.where(big, inward * np.abs(err), err)
        umax = sim.cfg.uav.turn_rate_max_rad_s
        return np.clip(err / sim.dt, -umax, umax)
