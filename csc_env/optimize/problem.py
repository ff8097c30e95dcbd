"""The mission-segregation problem for pymoo (docs/model.md §8, Tables 1 to 3).

Design vector (Table 2), in this column order::

    x = (n_cX, n_cY, N_S1, N_S2, N_S3, N_S4, psi0_deg, v_m_s)

The first six are integers, the last two real. Objectives (Table 1), minimised by pymoo::

    F = [f1, -f2],   f1 = sum_i N_Si,   f2 = sum_i q_Si
                     q_Si = (1 - phibar_Si(t_f) / phibar_Si(0)) * Phi_Si(0) / Phi_O(0)

Constraints (Table 3), feasible where ``G <= 0``::

    g1 = mean_i(phibar_Si(t_f) / phibar_Si(0)) - 0.5
    g2 = 0.6 - (sum_i N_DT_Si) / N_T

Each individual flies ``k = cfg.optimizer.seeds_per_individual`` missions, one per world seed of
:func:`search_seeds` (the same seeds for every individual and generation: common random numbers),
and its ``f2``, ``g1`` and ``g2`` are the means over those seeds. Missions are flown by
:func:`csc_env.experiment.runner.fly` (rows of :func:`csc_env.experiment.missions.run_missions`), the same
runner as ``csc compare`` / ``evaluate``.

Integers are kept integer by :class:`IntegerRepair`, which rounds only the six integer columns
after pymoo's real-coded operators (``FloatRandomSampling``, ``SBX``, ``PM``); an integer column is
searched over ``[lo - 0.5, hi + 0.5)`` so that rounding gives each integer the same share. That keeps NSGA-II
exactly as the paper describes it (one crossover probability, one mutation probability, over a
plain float matrix ``X`` that CSV files and duplicate elimination handle directly), where pymoo's
typed mixed-variable machinery would replace the mating with per-type operators of its own.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Sequence

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.core.repair import Repair

from csc_env.config import ConfigError, CSCConfig, DesignConfig
from csc_env.core.layout import design_from_vector
from csc_env.experiment.runner import fly
from csc_env.optimize.replication import (RaceParams, aggregate, current_front, replication_plan,
                                          within_budget, world_effects)

__all__ = [
    "VARIABLE_NAMES", "INTEGER_COLUMNS", "design_bounds", "validate_design_vector",
    "search_seeds", "reeval_seeds", "evaluate_design", "IntegerRepair", "SegregationProblem",
    "AdaptiveNSGA2", "SUMMARY_FIELDS", "design_key",
]

#: Column names of the design vector (Table 2).
VARIABLE_NAMES = ("n_cX", "n_cY", "N_S1", "N_S2", "N_S3", "N_S4", "psi0_deg", "v_m_s")
#: Columns that hold integers (sub-area split and team sizes).
INTEGER_COLUMNS = (0, 1, 2, 3, 4, 5)
#: Half-width (less a hair) added to each side of an integer column's bounds in the search space.
INTEGER_MARGIN = 0.5 - 1e-6


def design_bounds(cfg: CSCConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds ``(xl, xu)`` of the design vector from ``cfg.bounds`` (Table 2)."""
    b = cfg.bounds
    xl = np.array([b.n_cx[0], b.n_cy[0], *[b.team_size[0]] * 4, b.psi0_deg[0], b.speed_m_s[0]], float)
    xu = np.array([b.n_cx[1], b.n_cy[1], *[b.team_size[1]] * 4, b.psi0_deg[1], b.speed_m_s[1]], float)
    return xl, xu


def validate_design_vector(x: Sequence[float], cfg: CSCConfig, *, check_bounds: bool = True) -> DesignConfig:
    """Check one design vector and return it as a :class:`DesignConfig`.

    Raises:
        ConfigError: wrong length, a non-finite entry, a non-integer split or team size, a team
            of size 0, or (with ``check_bounds``) an entry outside ``cfg.bounds``; the message
            names the variable.
    """
    x = np.asarray(x, dtype=float).ravel()
    if x.shape != (8,):
        raise ConfigError(f"design vector must have 8 entries {VARIABLE_NAMES}, got {x.size}")
    for name, val in zip(VARIABLE_NAMES, x):
        if not math.isfinite(val):
            raise ConfigError(f"design vector: {name} must be finite, got {val!r}")
    for j in INTEGER_COLUMNS:
        if abs(x[j] - round(x[j])) > 1e-9:
            raise ConfigError(f"design vector: {VARIABLE_NAMES[j]} must be an integer, got {x[j]!r}")
    for j in range(2, 6):
        if round(x[j]) < 1:
            raise ConfigError(f"design vector: team size {VARIABLE_NAMES[j]} must be >= 1, got {int(round(x[j]))}")
    if x[7] <= 0:
        raise ConfigError(f"design vector: speed v_m_s must be > 0, got {x[7]!r}")
    if check_bounds:
        xl, xu = design_bounds(cfg)
        for j, name in enumerate(VARIABLE_NAMES):
            if not xl[j] - 1e-9 <= x[j] <= xu[j] + 1e-9:
                raise ConfigError(f"design vector: {name} = {x[j]:g} is outside the bounds "
                                  f"[{xl[j]:g}, {xu[j]:g}] (cfg.bounds)")
    nx, ny = cfg.region.nx, cfg.region.ny
    if not 1 <= round(x[0]) <= nx - 1:
        raise ConfigError(f"design vector: n_cX = {x[0]:g} must lie in [1, {nx - 1}] for a {nx}-cell-wide grid")
    if not 1 <= round(x[1]) <= ny - 1:
        raise ConfigError(f"design vector: n_cY = {x[1]:g} must lie in [1, {ny - 1}] for a {ny}-cell-high grid")
    return design_from_vector([float(round(v)) if j in INTEGER_COLUMNS else float(v) for j, v in enumerate(x)])


def search_seeds(cfg: CSCConfig) -> list[int]:
    """World seeds every individual is flown on: ``world_seed + i`` for ``i < k`` (common random numbers)."""
    k = cfg.optimizer.seeds_per_individual
    return [int(cfg.world_seed) + i for i in range(k)]


def reeval_seeds(cfg: CSCConfig) -> list[int]:
    """World seeds of the re-evaluation, disjoint from :func:`search_seeds`: ``world_seed + r + j``
    with ``r = optimizer.reeval_offset`` (default ``k``, right after the search worlds)."""
    o = cfg.optimizer
    r = o.seeds_per_individual if o.reeval_offset is None else o.reeval_offset
    return [int(cfg.world_seed) + r + j for j in range(o.reeval_seeds)]


def evaluate_design(cfg: CSCConfig, policy, x: Sequence[float], world_seeds: Sequence[int],
                    *, segregated: Optional[bool] = None) -> dict[str, Any]:
    """Fly design ``x`` on every world seed (one batch) and summarise the paper's metrics.

    Returns a JSON-friendly dict: ``f1`` (agents), ``f2``, ``g1``, ``g2`` (means over the seeds,
    Tables 1 and 3), ``f2_sd``, ``g1_sd``, ``g2_sd`` (sample sd, 0 for one seed),
    ``feasible`` (both mean constraints ``<= 0``: the feasibility NSGA-II sees),
    ``feasible_share`` (fraction of seeds whose mission is feasible), ``detected_fraction``
    (mean targets sighted / N_T) and the per-seed ``f2_per_seed``, ``g1_per_seed``,
    ``g2_per_seed``, ``detected_per_seed``, ``feasible_per_seed`` (in seed order).
    """

    design = validate_design_vector(x, cfg, check_bounds=False)
    m = fly(cfg, policy, world_seeds, design=design, segregated=segregated)
    f2 = np.array([r["f2"] for r in m])
    g1 = np.array([r["g1"] for r in m])
    g2 = np.array([r["g2"] for r in m])
    det = np.array([r["detected_sighting"] / r["n_targets"] if r["n_targets"] else 1.0 for r in m])
    sd = (lambda a: float(a.std(ddof=1)) if a.size > 1 else 0.0)
    return {
        "f1": int(sum(design.team_sizes)),
        "f2": float(f2.mean()), "g1": float(g1.mean()), "g2": float(g2.mean()),
        "f2_sd": sd(f2), "g1_sd": sd(g1), "g2_sd": sd(g2),
        "feasible": bool(g1.mean() <= 0 and g2.mean() <= 0),
        "feasible_share": float(np.mean([r["feasible"] for r in m])),
        "detected_fraction": float(det.mean()),
        "f2_per_seed": [float(v) for v in f2],
        "g1_per_seed": [float(v) for v in g1], "g2_per_seed": [float(v) for v in g2],
        "detected_per_seed": [float(v) for v in det],
        "feasible_per_seed": [bool(r["feasible"]) for r in m],
        "missions": len(m),
    }


class IntegerRepair(Repair):
    """Round the integer columns (:data:`INTEGER_COLUMNS`) of ``X`` and clip them to ``cfg.bounds``.

    The real columns (``psi0``, ``v``) are left untouched.
    """

    def _do(self, problem, X, **kwargs):
        X = np.array(X, dtype=float, copy=True)
        cols = list(INTEGER_COLUMNS)
        lo, hi = design_bounds(problem.cfg)
        X[:, cols] = np.clip(np.round(X[:, cols]), lo[cols], hi[cols])
        return X


#: Columns of a design's summary (the record fields a design's worlds decide).
SUMMARY_FIELDS = ("f1", "f2", "f2_mean", "g1", "g2", "f2_sd", "feasible", "feasible_share",
                  "detected_fraction", "worlds")


def design_key(x: np.ndarray) -> tuple:
    """The key of a design vector in :attr:`SegregationProblem.designs` (adaptive replication)."""
    return tuple(float(v) for v in np.asarray(x, float))


class SegregationProblem(Problem):
    """NSGA-II problem of the paper (Tables 1 to 3) over the eight design variables.

    ``_evaluate`` receives the whole population, validates every row (a bad vector raises
    :class:`~csc_env.config.ConfigError` before any mission runs) and hands all of it to the
    executor in one call (:mod:`csc_env.optimize.executors`), which returns results in row order.
    Every evaluation is appended to :attr:`records` (pickled with the problem, so a checkpoint
    carries the archive); the executor is not pickled and must be re-attached after loading.

    What NSGA-II sees of a design's worlds is :func:`~csc_env.optimize.replication.aggregate`
    (``optimizer.objective`` / ``optimizer.constraint``; the mean by default, the paper's):
    ``F = [f1, -f2]``, ``G = [g1, g2]`` of the aggregate.

    With ``optimizer.replication: fixed`` every design flies all ``seeds_per_individual`` worlds.
    With ``adaptive`` it first flies ``initial_worlds`` of them, and :meth:`race` (called by
    :class:`AdaptiveNSGA2` on the population merged with its offspring, before survival) adds
    worlds where :func:`~csc_env.optimize.replication.replication_plan` asks for them (at most
    ``race_budget`` per generation, :func:`~csc_env.optimize.replication.within_budget`). The
    per-world results live in :attr:`designs`, keyed by the design vector, so a design that
    NSGA-II proposes again (the same ``x`` in a later generation) reuses its worlds and keeps
    growing from there; the dict is pickled with the problem, so a resumed run races on the same
    numbers. Records of a design are updated in place as its worlds grow.

    Args:
        cfg: validated config (bounds, mission, optimizer settings).
        executor: object with ``evaluate(X, world_seeds) -> list[dict]`` and
            ``evaluate_each(X, seed_lists)`` (see executors).
    """

    def __init__(self, cfg: CSCConfig, executor=None):
        xl, xu = design_bounds(cfg)
        # the search space of an integer column is [lo - 0.5, hi + 0.5) (less a hair), so that
        # rounding gives every integer, the bounds included, the same share of it
        cols = list(INTEGER_COLUMNS)
        xl[cols] -= INTEGER_MARGIN
        xu[cols] += INTEGER_MARGIN
        super().__init__(n_var=8, n_obj=2, n_ieq_constr=2, xl=xl, xu=xu, vtype=float)
        self.cfg = cfg
        self.world_seeds = search_seeds(cfg)
        self.executor = executor
        self.records: list[dict[str, Any]] = []
        self.generation = 0
        self.missions = 0                       # missions flown by the search
        self.designs: dict[tuple, dict] = {}    # adaptive: per-world results by design vector
        self.race_log: list[dict] = []          # adaptive: one row per round of the race
        self.world_effect = np.zeros(len(self.world_seeds))  # adaptive: world_effects() of designs
        self.world_effect_g = np.zeros((len(self.world_seeds), 2))  # the same of g1, g2 (constraint_correction)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["executor"] = None  # pools and Ray handles do not survive a pickle
        return state

    def __setstate__(self, state):
        state.setdefault("missions", None)  # a checkpoint of an older csc-env
        state.setdefault("designs", {})
        state.setdefault("race_log", [])
        state.setdefault("world_effect", np.zeros(len(state["world_seeds"])))
        state.setdefault("world_effect_g", np.zeros((len(state["world_seeds"]), 2)))
        self.__dict__.update(state)

    @property
    def adaptive(self) -> bool:
        return self.cfg.optimizer.replication == "adaptive"

    # ------------------------------------------------------------------ aggregates
    def summarize(self, f1: int, f2, g1, g2, det, feas) -> dict[str, Any]:
        """A design's :data:`SUMMARY_FIELDS` from its per-world results (what NSGA-II sees)."""
        o = self.cfg.optimizer
        f2 = np.asarray(f2, float)
        g = np.column_stack([np.asarray(g1, float), np.asarray(g2, float)])
        val, G = aggregate(f2, g, objective=o.objective, quantile=o.objective_quantile, k=o.objective_k,
                           constraint=o.constraint, share=o.constraint_share)
        return {"f1": int(f1), "f2": val, "f2_mean": float(f2.mean()), "g1": float(G[0]), "g2": float(G[1]),
                "f2_sd": float(f2.std(ddof=1)) if f2.size > 1 else 0.0,
                "feasible": bool(np.all(G <= 0)), "feasible_share": float(np.mean(feas)),
                "detected_fraction": float(np.mean(det)), "worlds": int(f2.size)}

    def summary_of_result(self, r: dict) -> dict[str, Any]:
        return self.summarize(r["f1"], r["f2_per_seed"], r["g1_per_seed"], r["g2_per_seed"],
                              r["detected_per_seed"], r["feasible_per_seed"])

    def update_world_effects(self) -> None:
        """Re-estimate :attr:`world_effect` (and, with ``optimizer.constraint_correction``,
        :attr:`world_effect_g`) from every design's per-world results
        (:func:`~csc_env.optimize.replication.world_effects`)."""
        k = len(self.world_seeds)
        self.world_effect = world_effects([e["f2"] for e in self.designs.values()], k)
        if self.cfg.optimizer.constraint_correction:
            self.world_effect_g = np.column_stack(
                [world_effects([e[c] for e in self.designs.values()], k) for c in ("g1", "g2")])

    def corrected_constraints(self, e: dict) -> tuple[np.ndarray, np.ndarray]:
        """A design's per-world ``(g1, g2)``, net of the world effects with
        ``optimizer.constraint_correction`` (else as flown)."""
        g1, g2 = np.asarray(e["g1"], float), np.asarray(e["g2"], float)
        if self.cfg.optimizer.constraint_correction:
            return g1 - self.world_effect_g[:g1.size, 0], g2 - self.world_effect_g[:g2.size, 1]
        return g1, g2

    def summary_of_design(self, e: dict) -> dict[str, Any]:
        """A design's summary; with ``optimizer.world_correction`` its ``f2`` (what NSGA-II sees)
        is judged net of the world effects (``f2_mean`` stays the plain mean), and with
        ``optimizer.constraint_correction`` its ``g1``, ``g2`` as well."""
        f2 = np.asarray(e["f2"], float)
        if self.cfg.optimizer.world_correction:
            g1, g2 = self.corrected_constraints(e)
            s = self.summarize(e["f1"], f2 - self.world_effect[:f2.size], g1, g2, e["det"], e["feas"])
            s["f2_mean"] = float(f2.mean())
            s["f2_sd"] = float(f2.std(ddof=1)) if f2.size > 1 else 0.0
            return s
        return self.summarize(e["f1"], f2, e["g1"], e["g2"], e["det"], e["feas"])

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, X, out, *args, **kwargs):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        for i, row in enumerate(X):
            try:
                validate_design_vector(row, self.cfg)
            except ConfigError as exc:
                raise ConfigError(f"individual {i}: {exc}") from None
        if self.executor is None:
            raise RuntimeError("SegregationProblem has no executor attached (attach one after loading a checkpoint)")
        if self.adaptive:
            keys = self._fly_up_to(X, self.cfg.optimizer.initial_worlds)
            summaries = [self.summary_of_design(self.designs[k]) for k in keys]
        else:
            results = self.executor.evaluate(X, self.world_seeds)
            if len(results) != len(X):
                raise RuntimeError(f"executor returned {len(results)} results for {len(X)} designs")
            self.missions = (self.missions or 0) + sum(r["missions"] for r in results)
            summaries = [self.summary_of_result(r) for r in results]
            keys = [None] * len(X)
        out["F"] = np.array([[s["f1"], -s["f2"]] for s in summaries], dtype=float)
        out["G"] = np.array([[s["g1"], s["g2"]] for s in summaries], dtype=float)
        for row, s, key in zip(X, summaries, keys):
            rec = {"eval_id": len(self.records), "generation": self.generation}
            rec.update({name: (int(round(v)) if j in INTEGER_COLUMNS else float(v))
                        for j, (name, v) in enumerate(zip(VARIABLE_NAMES, row))})
            rec.update(s)
            if key is not None:
                self.designs[key]["records"].append(rec["eval_id"])
            self.records.append(rec)

    def _fly_up_to(self, X: np.ndarray, want: "int | Sequence[int]") -> list[tuple]:
        """Fly every design of ``X`` on the common worlds it lacks up to ``want`` worlds (one
        executor batch); returns the design keys. Designs already holding ``want`` worlds (a design
        proposed again) fly nothing."""
        want = np.broadcast_to(np.asarray(want, int), (len(X),))
        keys, todo, seeds = [], {}, []
        for x, w in zip(X, want):
            key = design_key(x)
            keys.append(key)
            e = self.designs.get(key)
            if e is None:
                e = self.designs[key] = {"x": list(key), "f1": int(round(sum(x[2:6]))), "f2": [], "g1": [],
                                         "g2": [], "det": [], "feas": [], "records": []}
            have = len(e["f2"])
            if w > have and key not in todo:
                todo[key] = len(seeds)
                seeds.append(self.world_seeds[have:int(w)])
        if todo:
            Xt = np.array([self.designs[k]["x"] for k in todo], float)
            results = self.executor.evaluate_each(Xt, seeds)
            if len(results) != len(Xt):
                raise RuntimeError(f"executor returned {len(results)} results for {len(Xt)} designs")
            for key, r in zip(todo, results):
                e = self.designs[key]
                e["f2"] += r["f2_per_seed"]
                e["g1"] += r["g1_per_seed"]
                e["g2"] += r["g2_per_seed"]
                e["det"] += r["detected_per_seed"]
                e["feas"] += r["feasible_per_seed"]
                self.missions = (self.missions or 0) + r["missions"]
            self.update_world_effects()
            for key in todo:
                e = self.designs[key]
                for idx in e["records"]:
                    self.records[idx].update(self.summary_of_design(e))
        return keys

    def race(self, X: np.ndarray) -> list[dict[str, Any]]:
        """Adaptive replication over the designs of ``X`` (population + offspring), rounds of
        :func:`~csc_env.optimize.replication.replication_plan` until it asks for nothing; returns
        every row's summary (what NSGA-II should now see of it). A no-op for fixed replication."""
        X = np.atleast_2d(np.asarray(X, float))
        if not self.adaptive:
            return []
        params = RaceParams.from_config(self.cfg.optimizer)
        budget = self.cfg.optimizer.race_budget or None
        keys = list(dict.fromkeys(design_key(x) for x in X))
        rnd = spent = 0
        while budget is None or spent < budget:
            ents = [self.designs[k] for k in keys]
            n = np.array([len(e["f2"]) for e in ents])
            cap = params.cap
            f2 = np.full((len(ents), cap), np.nan)
            g = np.full((len(ents), cap, 2), np.nan)
            for i, e in enumerate(ents):
                f2[i, :n[i]] = e["f2"]
                g[i, :n[i], 0], g[i, :n[i], 1] = self.corrected_constraints(e)
            now = [self.summary_of_design(e) for e in ents]
            front = current_front([s["f1"] for s in now], [s["f2"] for s in now],
                                  [[s["g1"], s["g2"]] for s in now])
            add = replication_plan(np.array([e["f1"] for e in ents]), f2, g, n, params, front=front)
            if budget is not None:
                add = within_budget(add, n, budget - spent, first=front)
            if not add.any():
                break
            spent += int(add.sum())
            rnd += 1
            sel = np.flatnonzero(add)
            m0 = self.missions
            self._fly_up_to(np.array([ents[i]["x"] for i in sel], float), n[sel] + add[sel])
            self.race_log.append({"generation": self.generation, "round": rnd, "designs": len(keys),
                                  "designs_added_to": int(len(sel)), "missions": int(self.missions - m0)})
        return [self.summary_of_design(self.designs[design_key(x)]) for x in X]


class AdaptiveNSGA2(NSGA2):
    """pymoo's NSGA-II with the race of adaptive replication before every survival.

    After the offspring are evaluated (on ``initial_worlds``), :meth:`SegregationProblem.race`
    runs on the current population merged with them, and every individual's ``F`` and ``G`` are
    refreshed from its worlds before rank and crowding are computed, so survival and the running
    front always judge the current numbers. Everything else is :class:`NSGA2`.
    """

    def _refresh(self, pop) -> None:
        if pop is None or len(pop) == 0:
            return
        summaries = self.problem.race(pop.get("X"))
        if not summaries:
            return
        pop.set("F", np.array([[s["f1"], -s["f2"]] for s in summaries], dtype=float))
        pop.set("G", np.array([[s["g1"], s["g2"]] for s in summaries], dtype=float))
        for ind in pop:
            ind.CV = None  # pymoo caches the violation: recomputed from the new G

    def _initialize_advance(self, infills=None, **kwargs):
        self._refresh(infills)
        super()._initialize_advance(infills=infills, **kwargs)

    def _advance(self, infills=None, **kwargs):
        if infills is not None:
            merged = Population.merge(self.pop, infills)
            self._refresh(merged)
            self.pop = merged[:len(self.pop)]
            infills = merged[len(self.pop):]
        return super()._advance(infills=infills, **kwargs)
