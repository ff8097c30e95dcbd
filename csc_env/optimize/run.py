"""The NSGA-II run: search, checkpoint every generation, resume, re-evaluate, write results.

:func:`optimize` drives pymoo's NSGA-II one generation at a time (``algorithm.next()``) over a
:class:`~csc_env.optimize.problem.SegregationProblem`, and after every generation writes

* ``checkpoint.pkl``: dill of ``{"algorithm", "generations_done", "history", "search_wall_s"}``
  (the algorithm carries the problem, its archive of evaluations and pymoo's random state);
* ``checkpoint.json``: the generation number of that checkpoint;
* ``evaluations.csv``: every design evaluated so far; ``generations.csv``: one row per generation.

When the search ends it re-evaluates the non-dominated designs on
:func:`~csc_env.optimize.problem.reeval_seeds` (disjoint from the search seeds), evaluates the
reference design (``cfg.mission.design``: the paper's Table 4 point in ``configs/paper.yaml``) the
same way, and writes ``pareto.csv``, ``pareto.json``, ``summary.json`` and ``pareto_front.png``.
Every file is written atomically (:mod:`csc_env.runs.files`), so a kill at any moment leaves each result
file whole or absent. ``optimize(..., resume=True)`` continues from the last checkpoint and gives
the same final front as an uninterrupted run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import yaml
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.config import Config
from pymoo.indicators.hv import HV
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.sampling.rnd import FloatRandomSampling
from pymoo.termination.max_gen import MaximumGenerationTermination
from tqdm.auto import tqdm

from csc_env.config import ConfigError, CSCConfig, config_to_dict, load_config
from csc_env.config.paper import PAPER_F1, PAPER_F2, TABLE4_DESIGN
from csc_env.experiment.runner import csv_text
from csc_env.optimize.checkpoint import load_checkpoint as load_verified, save_checkpoint
from csc_env.optimize.executors import make_executor
from csc_env.optimize.plots import plot_pareto_front
from csc_env.optimize.problem import (
    INTEGER_COLUMNS,
    AdaptiveNSGA2,
    VARIABLE_NAMES,
    IntegerRepair,
    SegregationProblem,
    design_key,
    reeval_seeds,
    search_seeds,
    validate_design_vector,
)
from csc_env.policy import make_policy
from csc_env.runs.files import write_json, write_text
from csc_env.runs.folders import RunFolder, check_run_kind
from csc_env.runs.procs import cap_workers, sigterm_raises

__all__ = ["build_algorithm", "optimize", "load_checkpoint", "front_of_records", "best_by_agents",
           "hypervolume", "hypervolume_reference", "CHECKPOINT", "EVALUATIONS_CSV"]

CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_INFO = "checkpoint.json"
CONFIG_FILE = "config.yaml"
EVALUATIONS_CSV = "evaluations.csv"
GENERATIONS_CSV = "generations.csv"
PARETO_CSV = "pareto.csv"
PARETO_JSON = "pareto.json"
SUMMARY_JSON = "summary.json"
PARETO_PNG = "pareto_front.png"
FINAL_FILES = (PARETO_CSV, PARETO_JSON, SUMMARY_JSON, PARETO_PNG)
# what a run writes into its folder (a reused folder loses all of them first)
RUN_FILES = (CONFIG_FILE, "checkpoint*.pkl", "checkpoint*.json", EVALUATIONS_CSV, GENERATIONS_CSV,
             *FINAL_FILES)


def build_algorithm(cfg: CSCConfig):
    """pymoo NSGA-II with the paper's settings (docs/model.md §8).

    ``SBX(prob=crossover_prob)`` (probability that a pair of parents is crossed) and
    ``PM(prob=1, prob_var=mutation_prob)`` (each variable of each child mutated with probability
    ``mutation_prob``, the usual GA reading of the paper's "mutation 0.2"), real-coded, followed
    by :class:`IntegerRepair` on the integer columns; duplicates eliminated. With
    ``optimizer.replication: adaptive``, :class:`AdaptiveNSGA2` (the same, with the race of
    adaptive replication before every survival).
    """

    o = cfg.optimizer
    algo = AdaptiveNSGA2 if o.replication == "adaptive" else NSGA2
    return algo(pop_size=o.population, sampling=FloatRandomSampling(),
                 crossover=SBX(prob=o.crossover_prob, eta=15),
                 mutation=PM(prob=1.0, prob_var=o.mutation_prob, eta=20),
                 repair=IntegerRepair(), eliminate_duplicates=True)


def _quiet_pymoo() -> None:
    Config.warnings["not_compiled"] = False
    Config.show_compile_hint = False


# ---------------------------------------------------------------------------- fronts and tables
def _nondominated(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Indices of points not dominated under (min f1, max f2)."""
    keep = []
    for i in range(len(f1)):
        dom = (f1 <= f1[i]) & (f2 >= f2[i]) & ((f1 < f1[i]) | (f2 > f2[i]))
        if not dom.any():
            keep.append(i)
    return np.array(keep, dtype=int)


def front_of_records(records: list[dict]) -> list[dict]:
    """The feasible non-dominated records (min ``f1``, max ``f2``), sorted by ``f1``."""
    feas = [r for r in records if r["feasible"]]
    if not feas:
        return []
    idx = _nondominated(np.array([r["f1"] for r in feas], float), np.array([r["f2"] for r in feas]))
    return sorted((feas[i] for i in idx), key=lambda r: (r["f1"], -r["f2"]))


def best_by_agents(records: list[dict]) -> dict[int, float]:
    """Best feasible ``f2`` for every agent count ``f1`` seen so far."""
    best: dict[int, float] = {}
    for r in records:
        if r["feasible"] and r["f2"] > best.get(r["f1"], -np.inf):
            best[r["f1"]] = r["f2"]
    return dict(sorted(best.items()))


def _csv_text(rows: list[dict], columns: Optional[list[str]] = None) -> str:
    return csv_text(rows, columns or (list(rows[0].keys()) if rows else []), float_format=".10g")


EVAL_COLUMNS = ["eval_id", "generation", *VARIABLE_NAMES, "f1", "f2", "g1", "g2", "feasible",
                "f2_sd", "feasible_share", "detected_fraction", "f2_mean", "worlds"]


def hypervolume_reference(cfg: CSCConfig) -> tuple[float, float]:
    """The fixed reference point ``(f1, f2)`` of every hypervolume a run reports: one agent more
    than the largest design the bounds allow (``4 * bounds.team_size[1] + 1``: 81 for the paper's
    Table 2) and no uncertainty removed (``f2 = 0``), so every design with ``f2 > 0`` counts."""
    return float(4 * cfg.bounds.team_size[1] + 1), 0.0


def hypervolume(f1, f2, ref: tuple[float, float]) -> float:
    """pymoo's hypervolume (``pymoo.indicators.hv.HV``) of the points ``(f1, -f2)`` (both minimised)
    from ``(ref_f1, -ref_f2)``; 0 for no points. Dominated points add nothing."""
    f1 = np.asarray(f1, float)
    if f1.size == 0:
        return 0.0
    F = np.column_stack([f1, -np.asarray(f2, float)])
    return float(HV(ref_point=np.array([ref[0], -ref[1]]))(F))


# ---------------------------------------------------------------------------- checkpoints
def _save_checkpoint(out: Path, state: dict) -> None:

    # checkpoint.pkl + checkpoint.json (sha256), the previous pair kept as checkpoint.prev.*
    save_checkpoint(out, state, info={"generation": state["generations_done"],
                                      "evaluations": len(state["algorithm"].problem.records)})


def _check_state(state) -> None:
    if not isinstance(state, dict) or not {"algorithm", "generations_done", "history"} <= set(state):
        raise ValueError("not a csc optimize checkpoint")


def load_checkpoint(out_dir: "str | Path") -> dict:
    """The state saved by the last completed generation of a run in ``out_dir``.

    The sha256 in ``checkpoint.json`` is verified before unpickling; a damaged latest checkpoint
    falls back to the previous generation's with a warning (:mod:`csc_env.optimize.checkpoint`).
    """

    return load_verified(out_dir, validate=_check_state)[0]


# ---------------------------------------------------------------------------- progress display
class _Progress:
    def __init__(self, total: int, initial: int, enabled: bool):
        self.enabled = enabled
        self.bar = None
        if enabled:

            self.bar = tqdm(total=total, initial=initial, desc="NSGA-II", unit="gen", file=sys.stderr,
                            dynamic_ncols=True)

    def update(self, row: dict, best: dict[int, float], front: list[dict]) -> None:
        if not self.enabled:
            return
        self.bar.set_postfix(feasible=f"{row['feasible_share']:.0%}", evals_s=f"{row['evals_per_s']:.1f}")
        shown = ", ".join(f"{r['f1']}:{r['f2']:.3f}" for r in front[:12])
        more = f" (+{len(front) - 12})" if len(front) > 12 else ""
        self.bar.write(
            f"gen {row['generation']:>3} | {row['evaluations']:>5} evals | feasible "
            f"{row['feasible_share']:>4.0%} | {row['evals_per_s']:6.1f} evals/s | "
            f"best feasible f2 per agent count on the front: {shown or 'none yet'}{more} "
            f"[{len(best)} agent counts feasible]", file=sys.stderr)
        self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------- the run
def optimize(cfg: Optional[CSCConfig], out_dir: "str | Path", *, executor: str = "process",
             workers: int = 1, address: Optional[str] = None, resume: bool = False,
             generations: Optional[int] = None, progress: bool = True, log: Callable[[str], None] = lambda s: print(s, file=sys.stderr),
             reuse: bool = False) -> dict[str, Any]:
    """Run (or resume) NSGA-II mission segregation and write the results to ``out_dir``.

    Args:
        cfg: validated config; ``None`` with ``resume`` (the run's saved ``config.yaml`` is used).
        out_dir: output folder (created). A fresh run refuses a folder that holds a checkpoint.
        executor: ``serial``, ``process`` or ``ray`` (see :mod:`csc_env.optimize.executors`).
        workers: processes (``process``) or CPUs of a local Ray instance.
        address: Ray cluster to join (``ray`` only).
        resume: continue the run in ``out_dir`` from its last checkpoint.
        generations: with ``resume``, a new total number of generations (at least the ones done),
            to extend a run; the saved ``config.yaml`` is updated.
        progress: show the per-generation progress display.
        reuse: a fresh run may take over a folder holding an old run's files (they are deleted).

    The folder is owned for the run's whole life (:class:`csc_env.runs.folders.RunFolder`): a second run
    into it fails at once naming the holder; ``status.json`` says running / finished / failed /
    interrupted; the finals are sealed by ``manifest.json``; a resume removes them before any work.

    Returns:
        The summary written to ``summary.json``.

    Raises:
        ConfigError: bad config, policy, reference design or output folder, before any mission runs.
    """

    _quiet_pymoo()
    out = Path(out_dir)
    with sigterm_raises():
        run = _owned_folder(out, cfg, resume=resume, generations=generations, reuse=reuse)
        with run:
            return _optimize(cfg, out, run, executor=executor, workers=workers, address=address,
                             resume=resume, generations=generations, progress=progress, log=log,
                             reuse=reuse)


def _owned_folder(out: Path, cfg: Optional[CSCConfig], *, resume: bool, generations, reuse: bool):
    """Lock ``out`` (a second run fails at once) after the checks that need no lock."""

    if not resume:
        if generations is not None:
            raise ConfigError("optimize: generations= is for extending a resumed run; set "
                              "optimizer.generations in the config of a fresh run")
        if cfg is None:
            raise ConfigError("optimize: a config is needed for a fresh run")
    else:

        if not out.is_dir():
            raise ConfigError(f"--resume {out}: no such run folder (no {CONFIG_FILE} there)")
        check_run_kind(out, "optimize", "--resume")  # not another command's folder
        if not (out / CONFIG_FILE).is_file():
            raise ConfigError(f"--resume {out}: no {CONFIG_FILE} there")
    run = RunFolder(out, kind="optimize", outputs=RUN_FILES)
    run.acquire()  # checks --out, takes the lock, removes a killed run's temporaries
    return run


def _optimize(cfg, out: Path, run, *, executor, workers, address, resume, generations, progress, log,
              reuse):
    if resume:
        saved = out / CONFIG_FILE
        if not saved.is_file():
            raise ConfigError(f"--resume {out}: no {CONFIG_FILE} there")
        saved_cfg = load_config(saved)
        if cfg is not None and config_to_dict(cfg) != config_to_dict(saved_cfg):
            raise ConfigError(f"--resume {out}: the given config differs from the run's saved "
                              f"{CONFIG_FILE}; a resumed run keeps its own settings")
        cfg = saved_cfg
        state = load_checkpoint(out)
        if generations is not None and generations != cfg.optimizer.generations:
            if generations < state["generations_done"]:
                raise ConfigError(f"--generations {generations}: the run in {out} has already done "
                                  f"{state['generations_done']} generations")

            cfg = cfg.replace(**{"optimizer.generations": generations})
            term = state["algorithm"].termination = MaximumGenerationTermination(generations)
            if state["generations_done"] >= generations:  # a new criterion starts as "not done"
                term.terminate()
                term.update(state["algorithm"])
            state["algorithm"].problem.cfg = cfg
    else:
        if (out / CHECKPOINT).exists() and not reuse:
            raise ConfigError(f"--out {out} already holds a run ({CHECKPOINT}); use --resume {out} "
                              f"or another --out")
        state = None
    o = cfg.optimizer
    # everything that can be wrong is checked before the first mission
    try:
        make_policy(o.policy, cfg)
    except ConfigError as exc:
        raise ConfigError(f"optimizer.policy: {exc}") from None
    ref_x = np.array(cfg.mission.design.as_vector(), float)
    validate_design_vector(ref_x, cfg, check_bounds=False)
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if executor == "process" or (executor == "ray" and not address):
        workers = cap_workers(workers, n_tasks=o.population, note=log)

    ex = make_executor(executor, cfg, o.policy, workers=workers, address=address)
    try:
        # the previous finals go now (a resume/extension), or the old run's files (a reused folder)
        if state is not None:
            run.begin_resume(extra_finals=FINAL_FILES, keep=(CONFIG_FILE, EVALUATIONS_CSV, GENERATIONS_CSV))
            if generations is not None and generations != saved_cfg.optimizer.generations:
                write_text(out / CONFIG_FILE, yaml.safe_dump(config_to_dict(cfg), sort_keys=False))
        else:
            run.open_fresh(reuse=reuse)
        if state is None:

            write_text(out / CONFIG_FILE, yaml.safe_dump(config_to_dict(cfg), sort_keys=False))
            problem = SegregationProblem(cfg)
            algorithm = build_algorithm(cfg)
            algorithm.setup(problem, termination=MaximumGenerationTermination(o.generations),
                            seed=o.seed, verbose=False)
            state = {"algorithm": algorithm, "generations_done": 0, "history": [], "search_wall_s": 0.0}
        algorithm = state["algorithm"]
        problem: SegregationProblem = algorithm.problem
        problem.executor = ex  # re-attach: the pool is not part of a checkpoint
        if state["generations_done"]:
            log(f"resuming {out} after generation {state['generations_done']} "
                f"({len(problem.records)} evaluations)")
        bar = _Progress(o.generations, state["generations_done"], progress)
        try:
            while algorithm.has_next():
                gen = state["generations_done"] + 1
                problem.generation = gen
                n0 = len(problem.records)
                t0 = time.perf_counter()
                algorithm.next()
                dt = time.perf_counter() - t0
                new = problem.records[n0:]
                best = best_by_agents(problem.records)
                front = front_of_records(problem.records)
                row = {
                    "generation": gen, "evaluations": len(problem.records), "new_evaluations": len(new),
                    "feasible_share": float(np.mean([r["feasible"] for r in new])) if new else 0.0,
                    "wall_s": dt, "evals_per_s": len(new) / dt if dt > 0 else 0.0,
                    "front_size": len(front),
                    "best_feasible_f2": max(best.values()) if best else float("nan"),
                    "front": ";".join(f"{r['f1']}:{r['f2']:.4f}" for r in front),
                    "missions": problem.missions,  # last: the earlier columns keep their places
                }
                state["history"].append(row)
                state["generations_done"] = gen
                state["search_wall_s"] += dt
                _save_checkpoint(out, state)
                write_text(out / EVALUATIONS_CSV, _csv_text(problem.records, EVAL_COLUMNS))
                write_text(out / GENERATIONS_CSV, _csv_text(state["history"]))
                bar.update(row, best, front)
        finally:
            bar.close()
        summary = _finish(cfg, out, state, ex, log)
        run.finish([CONFIG_FILE, EVALUATIONS_CSV, GENERATIONS_CSV, *FINAL_FILES],
                   generations=state["generations_done"])
        return summary
    finally:
        ex.close()


def _reference_label(x: np.ndarray) -> str:
    return "Table 4 (paper)" if np.allclose(x, TABLE4_DESIGN) else "reference (cfg.mission.design)"


def _x_dict(x) -> dict:
    return {name: (int(round(v)) if j in INTEGER_COLUMNS else float(v))
            for j, (name, v) in enumerate(zip(VARIABLE_NAMES, x))}


def _finish(cfg: CSCConfig, out: Path, state: dict, ex, log) -> dict[str, Any]:
    algorithm = state["algorithm"]
    problem: SegregationProblem = algorithm.problem
    opt = algorithm.opt
    front_x = np.zeros((0, 8))
    front_f = np.zeros((0, 2))
    front_g = np.zeros((0, 2))
    if opt is not None and len(opt) and np.any(opt.get("FEAS")):
        feas = opt.get("FEAS").ravel()
        front_x, front_f, front_g = opt.get("X")[feas], opt.get("F")[feas], opt.get("G")[feas]
        order = np.lexsort((front_f[:, 1], front_f[:, 0]))
        front_x, front_f, front_g = front_x[order], front_f[order], front_g[order]
    else:
        log("no feasible design found: the Pareto set is empty")
    re_seeds = reeval_seeds(cfg)
    se_seeds = search_seeds(cfg)
    t0 = time.perf_counter()
    reeval = ex.evaluate(front_x, re_seeds) if len(front_x) else []
    ref_x = np.array(cfg.mission.design.as_vector(), float)
    ref_search, ref_reeval = ex.evaluate(ref_x[None], se_seeds)[0], ex.evaluate(ref_x[None], re_seeds)[0]
    reeval_wall = time.perf_counter() - t0

    points = []
    for i in range(len(front_x)):
        p = {"index": i, **_x_dict(front_x[i]), "f1": int(round(front_f[i, 0])), "f2": float(-front_f[i, 1]),
             "g1": float(front_g[i, 0]), "g2": float(front_g[i, 1])}
        r = reeval[i]
        p.update({"reeval_f2_mean": r["f2"], "reeval_f2_sd": r["f2_sd"], "reeval_g1_mean": r["g1"],
                  "reeval_g2_mean": r["g2"], "reeval_feasible_share": r["feasible_share"],
                  "reeval_detected_fraction": r["detected_fraction"],
                  # the constraints as the search judged them (optimizer.constraint), on fresh worlds
                  "reeval_feasible": problem.summary_of_result(r)["feasible"]})
        if problem.adaptive:
            p["worlds"] = len(problem.designs[design_key(front_x[i])]["f2"])
        points.append(p)

    f1_ref, f2_ref = ref_search["f1"], ref_search["f2"]
    dominating = [p["index"] for p in points if p["f1"] <= f1_ref and p["f2"] >= f2_ref
                  and (p["f1"] < f1_ref or p["f2"] > f2_ref)]
    reaching = [p["index"] for p in points if p["f1"] <= f1_ref and p["f2"] >= f2_ref]
    dominating_re = [p["index"] for p in points if p["f1"] <= f1_ref
                     and p["reeval_f2_mean"] >= ref_reeval["f2"]
                     and (p["f1"] < f1_ref or p["reeval_f2_mean"] > ref_reeval["f2"])]
    reference = {
        "label": _reference_label(ref_x), "x": _x_dict(ref_x),
        "search": ref_search, "reeval": ref_reeval,
        "front_reaches": bool(reaching), "front_dominates": bool(dominating),
        "dominated_by": dominating, "dominated_by_on_reeval": dominating_re,
        "paper": {"f1": PAPER_F1, "f2_segregated": PAPER_F2[True], "f2_not_segregated": PAPER_F2[False]}
        if np.allclose(ref_x, TABLE4_DESIGN) else None,
    }
    n_eval = len(problem.records)
    k = len(se_seeds)
    missions = problem.missions if problem.missions is not None else n_eval * k
    o = cfg.optimizer
    hv_ref = hypervolume_reference(cfg)
    ok = [q for q in points if q["reeval_feasible"]]
    hv = {"reference_point": {"f1": hv_ref[0], "f2": hv_ref[1]},
          "of": "(f1, -f2), both minimised, pymoo.indicators.hv.HV; reference (4 * bounds.team_size[1] + 1, 0)",
          "search": hypervolume([q["f1"] for q in points], [q["f2"] for q in points], hv_ref),
          "reeval": hypervolume([q["f1"] for q in ok], [q["reeval_f2_mean"] for q in ok], hv_ref),
          "reeval_all_points": hypervolume([q["f1"] for q in points],
                                           [q["reeval_f2_mean"] for q in points], hv_ref),
          "reeval_points": len(ok)}
    replication = {"mode": o.replication, "objective": o.objective, "constraint": o.constraint}
    if o.objective == "quantile":
        replication["objective_quantile"] = o.objective_quantile
    if o.objective == "mean_minus_se":
        replication["objective_k"] = o.objective_k
    if o.constraint == "share":
        replication["constraint_share"] = o.constraint_share
    if problem.adaptive:
        worlds = np.array([len(e["f2"]) for e in problem.designs.values()])
        replication.update({
            "initial_worlds": o.initial_worlds, "cap": k, "worlds_step": o.worlds_step,
            "race_budget": o.race_budget, "world_correction": o.world_correction,
            "world_effects": [float(v) for v in problem.world_effect],
            "constraint_correction": o.constraint_correction,
            **({"world_effects_g1": [float(v) for v in problem.world_effect_g[:, 0]],
                "world_effects_g2": [float(v) for v in problem.world_effect_g[:, 1]]}
               if o.constraint_correction else {}),
            "race_z": o.race_z, "race_sd_floor": o.race_sd_floor, "designs": int(len(worlds)),
            "race_rounds": len(problem.race_log),
            "designs_by_worlds": {int(w): int((worlds == w).sum()) for w in np.unique(worlds)},
        })
    summary = {
        "complete": True,
        "generations": state["generations_done"], "population": cfg.optimizer.population,
        "evaluations": n_eval, "missions": missions, "seeds_per_individual": k,
        "replication": replication,
        "hypervolume": hv,
        "reeval_missions": len(front_x) * len(re_seeds),
        "search_wall_s": state["search_wall_s"],
        "missions_per_s": missions / state["search_wall_s"] if state["search_wall_s"] > 0 else None,
        "reeval_wall_s": reeval_wall, "executor": ex.name, "workers": ex.workers,
        "policy": cfg.optimizer.policy, "seed": cfg.optimizer.seed,
        "search_seeds": se_seeds, "reeval_seeds": re_seeds,
        "front_size": len(points), "reference": reference,
    }
    cols = ["index", *VARIABLE_NAMES, "f1", "f2", "g1", "g2", "reeval_f2_mean", "reeval_f2_sd",
            "reeval_g1_mean", "reeval_g2_mean", "reeval_feasible_share", "reeval_detected_fraction",
            "reeval_feasible", *(["worlds"] if problem.adaptive else [])]
    write_text(out / PARETO_CSV, _csv_text(points, cols))
    write_json(out / PARETO_JSON, {"variables": list(VARIABLE_NAMES), "objectives": ["f1 (min)", "f2 (max)"],
                                   "search_seeds": se_seeds, "reeval_seeds": re_seeds,
                                   "points": points, "reference": reference})

    plot_pareto_front(problem.records, points, reference, out / PARETO_PNG,
                      title=f"NSGA-II mission segregation: pop {cfg.optimizer.population}, "
                            f"{state['generations_done']} generations, "
                            + (f"{o.initial_worlds} to {k} worlds per design (adaptive)" if problem.adaptive
                               else f"{k} seed(s) per design"))
    write_json(out / SUMMARY_JSON, summary)
    log(f"done: {n_eval} evaluations ({missions} missions) in {state['search_wall_s']:.1f} s "
        f"search + {reeval_wall:.1f} s re-evaluation; {len(points)} non-dominated designs, "
        f"hypervolume {hv['search']:.3f} searched, {hv['reeval']:.3f} re-evaluated; "
        f"{reference['label']}: f1={f1_ref}, f2={f2_ref:.4f} "
        f"({'dominated by the front' if dominating else 'reached by the front' if reaching else 'not reached'}); "
        f"results in {out}")
    return summary
