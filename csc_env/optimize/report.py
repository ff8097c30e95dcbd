"""``csc report``: pick a design from a finished NSGA-II run and fly it segregated and not.

The point is chosen from the run's ``pareto.json``: with an agent budget ``N``, the non-dominated
design with the most agents ``f1 <= N`` (the best ``f2`` within the budget, since ``f2`` grows
along the front); without one, the design with the best ``f2``. It is flown with the run's
config and policy, segregated (four teams, the paper's strategy) and not (one team of all the
agents over the whole region, same starts), on the first search world for the figures and on the
run's re-evaluation worlds for the metrics, and the mission figures
(:func:`csc_env.experiment.plots.write_mission_figures`) and a metrics JSON/Markdown are written.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import numpy as np

from csc_env.config import ConfigError, load_config
from csc_env.experiment.missions import run_missions
from csc_env.experiment.plots import write_mission_figures
from csc_env.optimize.problem import (
    VARIABLE_NAMES,
    evaluate_design,
    reeval_seeds,
    search_seeds,
    validate_design_vector,
)
from csc_env.policy import make_policy
from csc_env.runs.files import write_json, write_text
from csc_env.runs.folders import open_finished_run, open_results_folder
from csc_env.runs.procs import sigterm_raises

__all__ = ["pick_point", "report", "default_out", "REPORT_FILES"]

#: What a report writes into its folder (a new report into the same folder replaces them).
REPORT_FILES = ("report.json", "report.md", "segregated_*", "not_segregated_*")


def pick_point(points: list[dict], agents: Optional[int] = None) -> dict:
    """The front point for an agent budget (see the module docstring).

    Raises:
        ConfigError: empty front, or no design within the budget (the message gives the smallest).
    """
    if not points:
        raise ConfigError("the run's Pareto set is empty (no feasible design was found)")
    if agents is None:
        return max(points, key=lambda p: (p["f2"], -p["f1"]))
    if agents < 1:
        raise ConfigError(f"--agents must be >= 1, got {agents}")
    within = [p for p in points if p["f1"] <= agents]
    if not within:
        raise ConfigError(f"--agents {agents}: no non-dominated design uses {agents} agents or "
                          f"fewer; the smallest uses {min(p['f1'] for p in points)}")
    return max(within, key=lambda p: (p["f1"], p["f2"]))


def _fmt(v: Any) -> str:
    return f"{v:.4f}" if isinstance(v, float) else str(v)


def default_out(run_dir: "str | Path", agents: Optional[int] = None) -> Path:
    """``RUN_DIR/report_<N>agents`` for an agent budget ``N`` (the budget asked for, not the
    picked design's count), ``RUN_DIR/report_best`` without one."""
    return Path(run_dir) / (f"report_{agents}agents" if agents is not None else "report_best")


def report(run_dir: "str | Path", agents: Optional[int] = None, out_dir: "str | Path | None" = None,
           gif: bool = False, cfg=None) -> dict[str, Any]:
    """Re-fly a front point of the run in ``run_dir`` segregated and not; write figures and metrics.

    Args:
        cfg: config to fly (default the run's ``config.yaml``).

    Returns:
        The metrics dict also written to ``report.json`` (``result["out"]``: the folder).
    """

    run = Path(run_dir)
    # only a whole, finished run: not a running, killed, failed, interrupted or stale one
    finished = open_finished_run(run, kind="optimize", needs=("pareto.json", "config.yaml"))
    cfg = load_config(finished.file("config.yaml")) if cfg is None else cfg
    try:
        points = json.loads(finished.file("pareto.json").read_text())["points"]
        if not isinstance(points, list):
            raise TypeError
    except (ValueError, KeyError, TypeError):
        raise ConfigError(f"{run}: pareto.json is damaged (no list of points)") from None
    point = pick_point(points, agents)
    x = [point[n] for n in VARIABLE_NAMES]
    design = validate_design_vector(x, cfg, check_bounds=False)
    out = Path(out_dir) if out_dir is not None else default_out(run, agents)
    policy = make_policy(cfg.optimizer.policy, cfg)
    with sigterm_raises(), open_results_folder(out, "report", REPORT_FILES) as owned:
        result = _fly(run, cfg, policy, point, x, design, out, agents, gif)
        owned.finish(["report.json", "report.md", *(str(Path(f).relative_to(out)) for f in result["figures"])])
    return result


def _fly(run: Path, cfg, policy, point: dict, x: list, design, out: Path, agents, gif: bool) -> dict:
    fig_seed = search_seeds(cfg)[0]
    seeds = reeval_seeds(cfg)

    result: dict[str, Any] = {"run": str(run), "agents_budget": agents, "point": point,
                              "figure_world_seed": fig_seed, "metric_world_seeds": seeds,
                              "policy": cfg.optimizer.policy}
    figures: list[str] = []
    for seg in (True, False):
        tag = "segregated" if seg else "not_segregated"
        frames: list = []

        def keep_frame(sim, frames=frames):
            frames.append((sim.k, sim.team_uncertainty()[0].astype(np.float32)))

        res = run_missions(cfg, policy, design=design, segregated=seg, world_seeds=[fig_seed],
                           record_paths=True, on_step=keep_frame if gif else None)
        if gif:  # map snapshots for the animation (see csc_env.experiment.plots.write_gif)
            res.extra["frames"] = [(0, res.sim.phi0[0].astype(np.float32))] + frames
        x_text = ", ".join(f"{v:.2f}" if isinstance(v, float) else str(v) for v in x)
        title = f"{'segregated' if seg else 'not segregated'}: x = ({x_text})"
        figures += [str(p) for p in write_mission_figures(res, out, prefix=f"{tag}_", title=title, gif=gif)]
        many = evaluate_design(cfg, policy, x, seeds, segregated=seg)
        result[tag] = {"figure_world": res.metrics[0].as_dict(), "over_reeval_seeds": many}
    seg_m, non_m = result["segregated"]["over_reeval_seeds"], result["not_segregated"]["over_reeval_seeds"]
    result["figures"] = figures
    result["out"] = str(out)
    write_json(out / "report.json", _jsonable(result))
    rows = [("f2 (fraction of uncertainty removed), mean", seg_m["f2"], non_m["f2"]),
            ("f2 sd", seg_m["f2_sd"], non_m["f2_sd"]),
            ("g1 (mean ratio - limit), mean", seg_m["g1"], non_m["g1"]),
            ("g2 (limit - detected fraction), mean", seg_m["g2"], non_m["g2"]),
            ("detected fraction, mean", seg_m["detected_fraction"], non_m["detected_fraction"]),
            ("feasible share", seg_m["feasible_share"], non_m["feasible_share"])]
    md = [f"# csc report: {point['f1']} agents",
          "", f"Run `{run}`, design x = " + ", ".join(f"{n} = {_fmt(point[n])}" for n in VARIABLE_NAMES),
          f"(search f2 = {point['f2']:.4f}); policy `{cfg.optimizer.policy}`; "
          f"metrics over world seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} worlds), "
          f"figures on world {fig_seed}.", "",
          "| metric | segregated | not segregated |", "|---|---|---|"]
    md += [f"| {name} | {a:.4f} | {b:.4f} |" for name, a, b in rows]
    md += ["", "Figures: " + ", ".join(f"`{Path(f).name}`" for f in figures), ""]
    write_text(out / "report.md", "\n".join(md))
    return result


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
