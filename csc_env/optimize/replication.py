"""Robust segregation: how a design's worlds are summed up, and which designs get more worlds.

Every design is flown on a prefix of one common world list (:func:`~csc_env.optimize.problem.search_seeds`):
a design with ``n`` worlds has flown worlds ``0 .. n-1`` of it, so any two designs share their
first ``min(n_i, n_j)`` worlds (common random numbers) and their difference can be judged world
by world, which cancels the part of the noise that the world itself causes.

Two pure functions, no state:

* :func:`aggregate` turns per-world results into what NSGA-II sees (``f2`` and ``G``): the mean
  (the paper), a lower quantile of ``f2`` or the mean less ``k`` standard errors, and constraints
  met on average or on a stated share of the worlds.
* :func:`replication_plan` is the race: given every design's per-world results so far, it says
  how many worlds each design gets next. It is called between generations, on the current
  population merged with its offspring, until it asks for nothing (see :class:`RaceParams`).

The rule (``f1``, the agent count, is exact; only ``f2`` and the constraints are noisy). For
designs ``i`` and ``j`` with ``m = min(n_i, n_j)`` common worlds, ``d = f2_j - f2_i`` world by
world, ``dbar`` its mean and ``se = max(sd(d), sd_floor) / sqrt(m)``:

* ``j`` *beats* ``i`` when ``dbar - z se > 0``, *loses* when ``dbar + z se < 0``, else the pair
  is *undecided*. Designs that differ only in ``psi0`` often fly the very same missions: two
  designs with identical results on every common world are a tie (decided) when they hold the
  same number of worlds, and with fewer agents the one beats the other; otherwise the pair is
  undecided, since NSGA-II would judge the one with fewer worlds on a luckier (or unluckier) mean.
* A design is *clearly feasible* when every constraint is met with ``z`` standard errors to spare
  (mean constraints: ``mean_c + z se_c <= 0``, ``se_c = max(sd_c, sd_floor) / sqrt(n)``; share
  constraints: the share of worlds meeting ``g_c <= 0``, less ``z`` binomial standard errors of
  the Laplace-smoothed share, is at least ``constraint_share``), *clearly infeasible* when one
  constraint is violated with ``z`` standard errors to spare, else its feasibility is in doubt.
* ``j`` is a *rival* of ``i`` when ``f1_j <= f1_i`` (only such a design can dominate ``i``) and ``j``
  is not clearly infeasible. ``i`` is *clearly dominated* when a clearly feasible rival beats it
  (with fewer agents, an identical mission record also dominates).
* Designs that are clearly infeasible or clearly dominated stop: no more worlds. For every other
  design ``i`` and every rival ``j`` of it that is not stopped, an undecided pair gives one more
  ``step`` of worlds to whichever of the two has fewer worlds (both when equal), so that the
  pair's common worlds grow; a design whose own feasibility is in doubt gets a ``step`` as well.
  Nobody goes past ``cap`` worlds.

A design clearly off the front therefore stops after its first worlds; designs whose place on
the front is in doubt, against a rival that is itself still in the running, are flown again. Neighbours on the front often differ by less than the
noise can resolve within the cap, so a generation's race may also be given a budget of worlds
(:func:`within_budget`), spent on the designs of the current front first, the fewest worlds first.

The designs on the current front (:func:`current_front`: feasible and non-dominated as NSGA-II
sees them now) are given worlds as well, up to the cap, whatever their rivals: unequal numbers of
worlds favour the designs with few (the extreme means of small samples), so a design that has
just entered the front on a couple of lucky worlds is flown again before it can push out designs
measured on ten.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ["RaceParams", "aggregate", "feasibility", "replication_plan", "within_budget", "current_front",
           "world_effects"]


@dataclass(frozen=True)
class RaceParams:
    """Parameters of :func:`replication_plan` (``optimizer.*`` of the config).

    Attributes:
        cap: most worlds a design may get (``seeds_per_individual``).
        step: worlds added to a doubtful design per round (``worlds_step``).
        z: standard errors a difference must clear (``race_z``).
        sd_floor: least per-world sd of a paired ``f2`` difference or of a constraint (``race_sd_floor``).
        constraint: ``"mean"`` or ``"share"`` (``constraint``).
        constraint_share: share of worlds on which a ``share`` constraint must hold.
    """

    cap: int
    step: int = 2
    z: float = 2.0
    sd_floor: float = 0.01
    constraint: str = "mean"
    constraint_share: float = 0.8

    @classmethod
    def from_config(cls, o) -> "RaceParams":
        return cls(cap=int(o.seeds_per_individual), step=int(o.worlds_step), z=float(o.race_z),
                   sd_floor=float(o.race_sd_floor), constraint=o.constraint,
                   constraint_share=float(o.constraint_share))


def aggregate(f2: np.ndarray, g: np.ndarray, *, objective: str = "mean", quantile: float = 0.2,
              k: float = 1.0, constraint: str = "mean", share: float = 0.8) -> tuple[float, np.ndarray]:
    """What NSGA-II sees of one design flown on ``n`` worlds.

    Args:
        f2: ``(n,)`` per-world ``f2``.
        g: ``(n, c)`` per-world constraints (feasible where ``<= 0``).
        objective: ``mean``; ``quantile``: the ``ceil(quantile n)``-th smallest ``f2`` (numpy's
            ``inverted_cdf``), so ``f2`` reaches it on at least ``(1 - quantile) n`` worlds;
            ``mean_minus_se``: ``mean - k sd / sqrt(n)`` (sample sd, 0 for one world).
        constraint: ``mean`` (the paper: the mean of ``g_c`` over the worlds); ``share``: the
            ``share`` quantile (``inverted_cdf``) of ``g_c``, which is ``<= 0`` exactly when
            ``g_c <= 0`` on at least ``share`` of the worlds.

    Returns:
        ``(f2_value, G)`` with ``G`` of shape ``(c,)``.
    """
    f2 = np.asarray(f2, float)
    g = np.asarray(g, float).reshape(len(f2), -1)
    if objective == "mean":
        val = float(f2.mean())
    elif objective == "quantile":
        val = float(np.quantile(f2, quantile, method="inverted_cdf"))
    elif objective == "mean_minus_se":
        sd = float(f2.std(ddof=1)) if len(f2) > 1 else 0.0
        val = float(f2.mean() - k * sd / np.sqrt(len(f2)))
    else:
        raise ValueError(f"unknown objective {objective!r}")
    if constraint == "mean":  # column by column: the same float as the mean of each alone
        G = np.array([g[:, c].mean() for c in range(g.shape[1])])
    elif constraint == "share":
        G = np.quantile(g, share, axis=0, method="inverted_cdf")
    else:
        raise ValueError(f"unknown constraint {constraint!r}")
    return val, np.asarray(G, float)


def feasibility(g: np.ndarray, n: np.ndarray, p: RaceParams) -> tuple[np.ndarray, np.ndarray]:
    """``(clearly_feasible, clearly_infeasible)`` masks of ``D`` designs (see the module docstring).

    Args:
        g: ``(D, cap, c)`` per-world constraints, only the first ``n[i]`` worlds of row ``i`` read.
        n: ``(D,)`` worlds flown per design (>= 1).
    """
    D, cap, c = g.shape
    mask = np.arange(cap)[None, :] < n[:, None]                       # (D, cap)
    nn = n[:, None].astype(float)                                     # (D, 1)
    if p.constraint == "mean":
        gz = np.where(mask[..., None], g, 0.0)
        mean = gz.sum(1) / nn
        var = np.where(mask[..., None], (g - mean[:, None, :]) ** 2, 0.0).sum(1) / np.maximum(nn - 1, 1)
        se = np.maximum(np.sqrt(var), p.sd_floor) / np.sqrt(nn)
        ok = mean + p.z * se <= 0
        bad = mean - p.z * se > 0
    else:
        met = (np.where(mask[..., None], g, np.inf) <= 0).sum(1)       # (D, c) worlds meeting g_c
        share = met / nn
        smooth = (met + 1.0) / (nn + 2.0)
        se = np.sqrt(smooth * (1 - smooth) / nn)
        ok = share - p.z * se >= p.constraint_share
        bad = share + p.z * se < p.constraint_share
    full = n >= p.cap  # nothing more to learn: the aggregate decides
    if full.any():
        _, G = zip(*(aggregate(np.zeros(int(n[i])), g[i, :n[i]], constraint=p.constraint,
                               share=p.constraint_share) for i in np.flatnonzero(full)))
        G = np.array(G)
        ok[full] = G <= 0
        bad[full] = G > 0
    return ok.all(axis=1), bad.any(axis=1)


def replication_plan(f1: np.ndarray, f2: np.ndarray, g: np.ndarray, n: np.ndarray,
                     p: RaceParams, *, front: Optional[np.ndarray] = None,
                     details: Optional[dict] = None) -> np.ndarray:
    """How many more worlds each of ``D`` designs gets in this round (the race of the module docstring).

    Args:
        f1: ``(D,)`` agent counts (exact).
        f2: ``(D, cap)`` per-world ``f2``; only the first ``n[i]`` entries of row ``i`` are read.
        g: ``(D, cap, c)`` per-world constraints, likewise.
        n: ``(D,)`` worlds flown so far (``1 <= n <= cap``).
        p: the rule's parameters.
        front: optional ``(D,)`` mask of the designs on the current front (what NSGA-II sees:
            feasible and non-dominated, :func:`current_front`); each of them below the cap
            gets a step too, since the front is the answer of the run.
        details: if given, filled with the masks ``stopped``, ``dominated``, ``infeasible``,
            ``feasible`` and the matrices ``beats[j, i]``, ``undecided[j, i]`` (for tests and logs).

    Returns:
        ``(D,)`` integers ``>= 0``: worlds to add (at most ``p.step``, never past ``p.cap``).
    """
    f1 = np.asarray(f1, float)
    n = np.asarray(n, int)
    D, cap = f2.shape[0], p.cap
    f2 = np.asarray(f2, float)[:, :cap]
    g = np.asarray(g, float)[:, :cap]
    feasible, infeasible = feasibility(g, n, p)

    # paired differences d[j, i, w] = f2[j, w] - f2[i, w] over the common worlds w < min(n_i, n_j)
    m = np.minimum(n[:, None], n[None, :])                                     # (D, D)
    common = np.arange(cap)[None, None, :] < m[..., None]                      # (D, D, cap)
    d = np.where(common, f2[:, None, :] - f2[None, :, :], 0.0)
    mf = m.astype(float)
    dbar = d.sum(2) / mf
    var = np.where(common, (d - dbar[..., None]) ** 2, 0.0).sum(2) / np.maximum(mf - 1, 1)
    se = np.maximum(np.sqrt(var), p.sd_floor) / np.sqrt(mf)
    identical = ~np.any(common & (d != 0), axis=2)
    beats = (dbar - p.z * se > 0) | (identical & (f1[:, None] < f1[None, :]))
    loses = dbar + p.z * se < 0
    # twins (same agents, same missions so far) are a tie only on the same worlds: otherwise the
    # one with fewer worlds is judged on a luckier or unluckier mean, so it catches up
    tie = identical & (n[:, None] == n[None, :])

    rival = (f1[:, None] <= f1[None, :]) & ~np.eye(D, dtype=bool) & ~infeasible[:, None]  # rival[j, i]
    dominated = np.any(rival & beats & feasible[:, None], axis=0)
    stopped = dominated | infeasible
    undecided = rival & ~stopped[:, None] & ~stopped[None, :] & ~beats & ~loses & ~tie

    want = np.zeros(D, bool)
    jj, ii = np.nonzero(undecided)
    low = np.minimum(n[jj], n[ii])
    want[jj[n[jj] == low]] = True
    want[ii[n[ii] == low]] = True
    want |= ~stopped & ~feasible                                              # feasibility in doubt
    if front is not None:
        want |= np.asarray(front, bool)
    add = np.where(want, np.minimum(p.step, cap - n), 0)
    if details is not None:
        details.update(stopped=stopped, dominated=dominated, infeasible=infeasible, feasible=feasible,
                       beats=beats, undecided=undecided)
    return np.maximum(add, 0).astype(int)


def within_budget(add: np.ndarray, n: np.ndarray, budget: int,
                  first: Optional[np.ndarray] = None) -> np.ndarray:
    """``add`` cut to at most ``budget`` worlds in all: the designs of ``first`` (the current
    front) are served first, then the others; within each, those with the fewest worlds first
    (ties by position), each in full while the budget lasts, the next one in part.

    The race of a generation stops when its budget (``optimizer.race_budget``) is spent, so the
    missions of a run are bounded by ``initial_worlds x evaluations + race_budget x generations``.
    """
    add = np.asarray(add, int)
    out = np.zeros_like(add)
    left = int(budget)
    first = np.zeros(len(add), bool) if first is None else np.asarray(first, bool)
    for i in sorted(np.flatnonzero(add > 0), key=lambda i: (not first[i], int(n[i]), int(i))):
        if left <= 0:
            break
        out[i] = min(int(add[i]), left)
        left -= out[i]
    return out


def current_front(f1: np.ndarray, f2: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Mask of the designs NSGA-II now sees on the front: ``G <= 0`` and no feasible design with
    ``f1`` no larger and ``f2`` no smaller, one of them strictly (``f2``, ``G``: the aggregates)."""
    f1 = np.asarray(f1, float)
    f2 = np.asarray(f2, float)
    ok = np.all(np.asarray(G, float).reshape(len(f1), -1) <= 0, axis=1)
    dom = ((f1[:, None] <= f1[None, :]) & (f2[:, None] >= f2[None, :])
           & ((f1[:, None] < f1[None, :]) | (f2[:, None] > f2[None, :])) & ok[:, None])
    return ok & ~dom.any(axis=0)


def world_effects(rows, cap: int) -> np.ndarray:
    """How much easier or harder each common world is, from every design's per-world ``f2``.

    With common worlds, ``f2`` of design ``i`` on world ``k`` is roughly ``mu_i + b_k + noise``,
    and every design flies the same first worlds: a design judged on worlds 0 and 1 only carries
    their ``b`` into its mean, and when those are easy worlds it looks better than a design
    judged on ten. ``b_k - b_0`` is the mean, over the designs that flew world ``k``, of
    ``f2_ik - f2_i0``; the effects are then centred on the worlds flown so far, so that
    ``mean_k<n (f2_ik - b_k)`` estimates the design's mean over all of them whatever its ``n``.

    Args:
        rows: per design, its per-world ``f2`` (worlds ``0 .. n-1``).
        cap: length of the world list.

    Returns:
        ``(cap,)`` effects; 0 for a world nobody has flown.
    """
    total = np.zeros(cap)
    count = np.zeros(cap)
    for r in rows:
        r = np.asarray(r, float)[:cap]
        if r.size:
            total[:r.size] += r - r[0]
            count[:r.size] += 1
    known = count > 0
    rel = np.where(known, total / np.maximum(count, 1), 0.0)
    if known.any():
        rel[known] -= rel[known].mean()
    return rel
