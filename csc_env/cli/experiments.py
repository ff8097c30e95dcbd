"""``csc simulate``, ``csc compare`` and ``csc evaluate``: missions and experiments.

``csc simulate`` flies one mission and writes ``metrics.json`` plus the figures of the paper's
Figs. 6 and 7. ``csc compare`` (the paper's main experiment) flies the config's design point over
many world seeds, segregated and not, for each fusion mode and policy, beside the paper's
53.89 % and 12.99 %. ``csc evaluate`` flies every policy (learned or scripted) on the same
held-out worlds. The two experiments are the same runner (:mod:`csc_env.experiment.runner`) with the
same writers and plot style.

Seeds (``docs/mission.md``): world ``w`` is flown with sensor seed ``cfg.sensor_seed + w`` and
policy seed ``--policy-seed`` (default 0), so a mission's numbers do not depend on which
command, batch or worker flew it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from csc_env.cli.args import (
    MAX_SEED,
    add_common,
    add_policy_seed,
    add_workers,
    add_worlds,
    check_out,
    check_range,
    parse_overrides,
    progress_enabled,
    world_seeds,
)
from csc_env.config import ConfigError, load_config
from csc_env.config.limits import check_size
from csc_env.config.paper import PAPER_F2, is_table4_point, paper_f2_text
from csc_env.core.simulation import STREAM_SEED_FLOOR
from csc_env.experiment.missions import run_missions
from csc_env.experiment.plots import plot_summary, write_mission_figures
from csc_env.experiment.runner import (
    EVALUATE_TABLE,
    METRICS,
    Setting,
    evaluate_policies,
    format_stat,
    markdown_table,
    mission_row,
    paired_ratios,
    prepare_settings,
    ratios_markdown,
    run_experiment,
    run_info,
    summarise,
    write_csv,
    write_evaluation,
)
from csc_env.policy import make_policy, policy_names
from csc_env.runs.files import write_json, write_text
from csc_env.runs.folders import open_results_folder
from csc_env.runs.procs import sigterm_raises, usable_cpus

__all__ = ["register", "simulate", "compare", "evaluate"]

FUSIONS = ("consensus", "sum", "none")

#: What each results command writes into its --out (a new run of the same kind replaces them).
SIMULATE_FILES = ("metrics.json", "paths.png", "uncertainty.png", "uncertainty.csv", "mission.gif")
COMPARE_FILES = ("per_world.csv", "compare.csv", "compare.md", "compare.json", "ratios.csv",
                 "compare.png")
EVALUATE_FILES = ("per_world.csv", "summary.csv", "summary.md", "summary.json", "evaluate.png")
REUSE_HELP = ("a folder holding results of the same command is replaced (its old files go "
              "first); one holding another kind of run, or in use by a live run, is refused")


def _owned(out: Path, kind: str, files) -> "object":
    """Lock ``out`` for this run and delete the previous results of the same kind (see
    :func:`csc_env.runs.folders.open_results_folder`)."""

    return open_results_folder(out, kind, files)


def _finish(run, out: Path, files) -> None:
    """Seal the run: its final files (paths under ``out`` or names in it) in ``manifest.json``."""
    names = []
    for f in files:
        f = Path(f)
        names.append(str(f.relative_to(out)) if f.is_relative_to(out) and f != out else str(f))
    run.finish(names)


def _load(args, extra=None):
    overrides = parse_overrides(args.set)
    overrides.update(extra or {})
    return load_config(args.config, overrides=overrides)


def _check_policy(spec: str, cfg, flag: str = "--policy"):
    try:
        return make_policy(spec, cfg)
    except ConfigError as exc:
        raise ConfigError(f"{flag}: {exc}") from None


def _prepare(cfg, settings, flag: str = "--policies") -> list:
    """Every setting built once (config, design, policy) before any output folder is opened."""
    try:
        return prepare_settings(cfg, settings)
    except ConfigError as exc:
        raise ConfigError(f"{flag}: {exc}") from None


def _check_sizes(cfg, fusions, worlds: int, batch: int, workers: int,
                 batch_name: str = "worlds per batch (--batch)") -> None:
    """Refuse a batch x workers that cannot fit in memory, before any setting is built: each
    process flies up to ``batch`` worlds at once (``csc_env.config.limits``)."""
    processes = max(1, min(workers, usable_cpus(), worlds))
    per_process = -(-worlds // processes)
    for fusion in dict.fromkeys(fusions):
        c = cfg if fusion == cfg.fusion.mode else cfg.replace(**{"fusion.mode": fusion})
        check_size(c, what=f"the run (fusion {fusion})" if len(fusions) > 1 else "the run",
                   copies=max(1, min(batch, per_process)), processes=processes,
                   copies_name=batch_name, processes_name="processes (--workers)")


def _split(text: str, flag: str) -> list:
    items = [p.strip() for p in str(text).split(",") if p.strip()]
    if not items:
        raise ConfigError(f"{flag}: give at least one value")
    return items


def _fusions(text: str) -> list:
    fus = _split(text, "--fusion")
    for f in fus:
        if f not in FUSIONS:
            raise ConfigError(f"--fusion: unknown fusion mode {f!r}; choose from {', '.join(FUSIONS)}")
    return fus


# ----------------------------------------------------------------------------- simulate
def simulate(args) -> int:
    """``csc simulate``: one mission, metrics table, ``metrics.json`` and figures."""
    out = check_out(args.out)
    extra = {"fusion.mode": _fusions(args.fusion)[0]} if args.fusion else {}
    if args.fusion and len(_fusions(args.fusion)) != 1:
        raise ConfigError("--fusion: simulate flies one mission, give one fusion mode")
    cfg = _load(args, extra)
    policy = _check_policy(args.policy, cfg)
    segregated = False if args.no_segregation else cfg.mission.segregated
    world_seed = cfg.world_seed if args.world_seed is None else args.world_seed
    check_range("--world-seed", world_seed, 0, MAX_SEED)
    check_range("--policy-seed", args.policy_seed, 0, MAX_SEED)
    check_range("--gif-every", args.gif_every, 1)
    frames = cfg.mission.n_steps // args.gif_every + 2 if args.gif else 0
    check_size(cfg, what="the mission", frames=frames, record_paths=True)

    with sigterm_raises(), _owned(out, "simulate", SIMULATE_FILES) as run:
        return _simulate(args, cfg, policy, segregated, world_seed, out, run)


def _simulate(args, cfg, policy, segregated, world_seed, out, run) -> int:
    frames: list = []

    def keep_frame(sim):
        if sim.k % args.gif_every == 0 or sim.k == sim.n_steps:
            frames.append((sim.k, sim.team_uncertainty()[0].astype(np.float32)))

    res = run_missions(cfg, policy, segregated=segregated, world_seeds=[world_seed],
                       policy_seed=args.policy_seed, record_paths=True,
                       progress=progress_enabled(args), on_step=keep_frame if args.gif else None)
    if args.gif:
        res.extra["frames"] = [(0, res.sim.phi0[0].astype(np.float32))] + frames
    m = res.metrics[0]
    doc = {
        "config": str(args.config), "overrides": parse_overrides(args.set),
        "policy": args.policy, "segregated": bool(segregated), "fusion": cfg.fusion.mode,
        "world_seed": int(world_seed), "sensor_seed": int(res.sensor_seeds[0]),
        "policy_seed": int(args.policy_seed), "design": list(res.sim.layout.design.as_vector()),
        "n_agents": int(res.sim.n_agents), "n_steps": int(res.sim.n_steps),
        "wall_time_s": float(res.wall_time_s), "summary": mission_row(m),
        "metrics": m.as_dict(),
        "paper_f2": PAPER_F2[bool(segregated)] if is_table4_point(cfg) else None,
        "info": run_info(),
    }
    write_json(out / "metrics.json", doc)
    label = (f"{args.policy}, {'segregated' if segregated else 'not segregated'}, "
             f"fusion {cfg.fusion.mode}, {res.sim.n_agents} UAVs")
    files = [] if args.no_figures else write_mission_figures(res, out, title=label, gif=args.gif)
    _finish(run, out, [out / "metrics.json", *files])
    _print_mission_table(doc, m, res, label, files, out, quiet=args.quiet)
    return 0


def _console(width: int):
    return Console(width=None if sys.stdout.isatty() else width)


def _print_mission_table(doc, m, res, label, files, out, quiet=False):
    con = _console(120)
    tab = Table(title=escape(f"csc simulate: {label}, world {doc['world_seed']}"))
    tab.add_column("metric")
    tab.add_column("value", justify="right")
    tab.add_column("note")
    seg = doc["segregated"]
    tab.add_row("f1 (agents)", str(m.f1), "")
    tab.add_row("f2 (uncertainty removed)", f"{100 * m.f2:.2f} %",
                f"paper {100 * PAPER_F2[seg]:.2f} % ({'seg.' if seg else 'no seg.'})"
                if doc["paper_f2"] is not None else "")
    for j, (q, r) in enumerate(zip(np.atleast_1d(m.q), np.atleast_1d(m.ratio))):
        name = f"S{j + 1}" if seg else "O"
        tab.add_row(f"  q_{name}", f"{100 * q:.2f} %", f"φ̄(t_f)/φ̄(0) = {r:.3f}")
    tab.add_row("g1 (<= 0)", f"{m.g1:+.3f}", "mean φ̄ ratio - 0.5")
    tab.add_row("g2 (<= 0)", f"{m.g2:+.3f}", "0.6 - sighted / N_T")
    tab.add_row("feasible", str(m.feasible), "")
    tab.add_row("detected (sighting)", f"{m.detected_sighting} / {m.n_targets}", "Z = 1 seen")
    tab.add_row("detected (belief)", f"{m.detected_belief} / {m.n_targets}",
                f"P >= p_detect at t_f; {m.false_belief} false")
    tab.add_row("wall reflections", str(m.reflections), "")
    tab.add_row("wall time", f"{1e3 * res.wall_time_s:.0f} ms", f"{res.sim.n_steps} steps")
    con.print(tab)
    if not quiet:
        con.print(escape(f"wrote {out / 'metrics.json'}" + "".join(f"\n      {f}" for f in files)))


# ----------------------------------------------------------------------------- experiments
def _write_experiment(out: Path, stem: str, rows, summary, doc: dict, md: str, *, figures: bool,
                      plot_kw: dict) -> list:
    write_csv(out / "per_world.csv", rows)
    write_csv(out / f"{stem}.csv", summary)
    write_text(out / f"{stem}.md", md)
    write_json(out / f"{stem}.json", doc)
    files = [out / n for n in ("per_world.csv", f"{stem}.csv", f"{stem}.md", f"{stem}.json")]
    if figures:
        files.append(plot_summary(summary, rows, out / f"{plot_kw.pop('name')}.png", **plot_kw))
    return files


def compare(args) -> int:
    """``csc compare``: the config's design point over many worlds, segregated vs. not."""

    out = check_out(args.out)
    cfg = _load(args)
    seeds = world_seeds(args)
    check_range("--workers", args.workers, 1)
    check_range("--batch", args.batch, 1)
    check_range("--policy-seed", args.policy_seed, 0, MAX_SEED)
    policies = _split(args.policies, "--policies")
    fusions = _fusions(args.fusion)
    _check_sizes(cfg, fusions, len(seeds), args.batch, args.workers)
    settings = _prepare(cfg, [Setting(p, f, seg) for p in policies for f in fusions
                              for seg in (True, False)])

    with sigterm_raises(), _owned(out, "compare", COMPARE_FILES) as run:
        return _compare(args, cfg, seeds, policies, fusions, settings, out, run)


def _compare(args, cfg, seeds, policies, fusions, settings, out, run) -> int:
    t0 = time.perf_counter()
    rows = run_experiment(cfg, settings, seeds, policy_seed=args.policy_seed, workers=args.workers,
                          batch=args.batch, progress=progress_enabled(args),
                          log=lambda s: print(s, file=sys.stderr))
    wall = time.perf_counter() - t0
    table4 = is_table4_point(cfg)
    summary = summarise(rows, paper=table4)
    ratios = paired_ratios(rows)
    d = cfg.mission.design
    header = (f"## csc compare: {args.config}, design x = ({d.n_cx}, {d.n_cy}, "
              f"{', '.join(map(str, d.team_sizes))}, {d.psi0_deg:g}, {d.speed_m_s:g}), "
              f"world seeds {seeds[0]}..{seeds[-1]}")
    md = "\n".join([header, "", markdown_table(summary),
                    "Segregated vs. not, paired over the same worlds:", "",
                    ratios_markdown(ratios),
                    "Cells: mean ± sd [min, max] over the worlds. The paper (Table 4 point, "
                    f"gradient controller, consensus fusion): {paper_f2_text()}.", ""])
    doc = {"config": str(args.config), "overrides": parse_overrides(args.set), "worlds": seeds,
           "policies": policies, "fusion": fusions, "policy_seed": args.policy_seed,
           "paper_f2": {"segregated": PAPER_F2[True], "not_segregated": PAPER_F2[False]},
           "summary": summary, "ratios": ratios, "wall_time_s": wall, "workers": args.workers,
           "info": run_info()}
    files = _write_experiment(out, "compare", rows, summary, doc, md, figures=not args.no_figures,
                              plot_kw={"name": "compare", "by": "fusion",
                                       "paper": PAPER_F2 if table4 else None,
                                       "title": f"{args.config}: {len(seeds)} worlds per bar "
                                                f"(mean, sd, min-max); ★ paper"})
    write_csv(out / "ratios.csv", ratios)
    files.insert(2, out / "ratios.csv")
    _finish(run, out, files)
    _print_compare(summary, ratios, wall, files, quiet=args.quiet)
    return 0


def _print_compare(summary, ratios, wall, files, quiet=False):
    con = _console(150)
    # rich reads "[min, max]" as markup: escape every text it renders
    tab = Table(title=escape("csc compare: f2 = uncertainty removed (mean ± sd [min, max])"))
    for c in ("policy", "fusion", "seg.", "f2 (%)", "paper", "sighted", "belief", "g1", "g2"):
        tab.add_column(c)
    for s in summary:
        tab.add_row(escape(s["policy"]), s["fusion"], "yes" if s["segregated"] else "no",
                    escape(format_stat(s, METRICS[0])),
                    f"{100 * s['paper_f2']:.2f}" if s["paper_f2"] is not None else "",
                    f"{s['detected_sighting_mean']:.1f}", f"{s['detected_belief_mean']:.1f}",
                    f"{s['g1_mean']:+.3f}", f"{s['g2_mean']:+.3f}")
    con.print(tab)
    for r in ratios:
        con.print(escape(f"{r['policy']:>10s} / {r['fusion']:<9s}: seg {100 * r['f2_seg_mean']:.1f} % "
                         f"vs no-seg {100 * r['f2_noseg_mean']:.1f} %, ratio {r['ratio_of_means']:.2f}, "
                         f"seg wins in {100 * r['seg_better_fraction']:.0f} % of worlds"))
    if not quiet:
        con.print(escape(f"{wall:.1f} s; wrote " + ", ".join(str(f) for f in files)))


def evaluate(args) -> int:
    """``csc evaluate``: every policy on the same held-out worlds; table, files and plot."""

    out = check_out(args.out if args.out is not None else
                    Path("results") / f"evaluate_{Path(args.config).stem}")
    cfg = _load(args)
    seeds = world_seeds(args, hi=STREAM_SEED_FLOOR)
    check_range("--workers", args.workers, 1)
    check_range("--policy-seed", args.policy_seed, 0, MAX_SEED)
    _check_sizes(cfg, [cfg.fusion.mode], len(seeds), len(seeds), args.workers,
                 batch_name="worlds flown at once (--worlds / --workers)")
    specs = _prepare(cfg, [Setting(p) for p in _split(args.policies, "--policies")])

    with sigterm_raises(), _owned(out, "evaluate", EVALUATE_FILES) as run:
        return _evaluate(args, cfg, seeds, specs, out, run)


def _evaluate(args, cfg, seeds, specs, out, run) -> int:
    res = evaluate_policies(cfg, specs, seeds, progress=progress_enabled(args), workers=args.workers,
                            policy_seed=args.policy_seed)
    title = (f"csc evaluate: {Path(args.config).name}, {cfg.n_agents} UAVs, "
             f"{cfg.region.nx}x{cfg.region.ny} cells, {cfg.mission.n_steps} steps")
    write_evaluation(res, out, title, info={"config": str(args.config),
                                         "overrides": parse_overrides(args.set), **run_info()})
    _finish(run, out, EVALUATE_FILES)
    print(markdown_table(res["summary"], **EVALUATE_TABLE), end="")
    if not args.quiet:
        print(f"wrote {out}/summary.md, summary.csv, per_world.csv, summary.json, evaluate.png")
    return 0


# ----------------------------------------------------------------------------- register
def register(sub) -> None:
    """Add ``simulate``, ``compare`` and ``evaluate`` to the ``csc`` sub-command parser."""

    names = ", ".join(policy_names())
    s = sub.add_parser("simulate", help="fly one mission; metrics table, metrics.json, figures",
                       description="Fly one mission and write metrics.json, the figures of the "
                                   "paper's Figs. 6 and 7 (paths.png, uncertainty.png with its "
                                   "numbers in uncertainty.csv) and an animation with --gif.")
    add_common(s, config="configs/paper.yaml", out="results/simulate",
               out_help=f"output folder; {REUSE_HELP}")
    s.add_argument("--policy", default="gradient",
                   help=f"controller: {names} (default: %(default)s)")
    s.add_argument("--no-segregation", action="store_true",
                   help="one team over the whole region (the paper's comparison)")
    s.add_argument("--fusion", default=None, metavar="MODE",
                   help=f"override fusion.mode: one of {', '.join(FUSIONS)}")
    s.add_argument("--world-seed", type=int, default=None, help="world seed (default: the config's)")
    add_policy_seed(s)
    s.add_argument("--gif", action="store_true", help="also write mission.gif")
    s.add_argument("--gif-every", type=int, default=2,
                   help="steps between GIF frames (default: %(default)s)")
    s.add_argument("--no-figures", action="store_true", help="write metrics.json only")
    s.set_defaults(func=simulate)

    c = sub.add_parser("compare", help="segregated vs. not over many worlds (the paper's claim)",
                       description="Fly the config's design point over world seeds "
                                   "FIRST..FIRST+W-1, segregated and not, for each fusion mode and "
                                   "policy; write compare.csv/.md/.json, ratios.csv, "
                                   "per_world.csv, compare.png.")
    add_common(c, config="configs/paper.yaml", out="results/compare",
               out_help=f"output folder; {REUSE_HELP}")
    add_worlds(c)
    c.add_argument("--policies", default="gradient,lawnmower,random",
                   help=f"comma-separated policies among {names} (default: %(default)s)")
    c.add_argument("--fusion", default="consensus,sum", metavar="MODES",
                   help=f"comma-separated fusion modes among {', '.join(FUSIONS)} "
                        "(default: %(default)s)")
    add_workers(c)
    c.add_argument("--batch", type=int, default=10,
                   help="worlds per batch of the core (memory; default: %(default)s)")
    add_policy_seed(c)
    c.add_argument("--no-figures", action="store_true", help="tables only")
    c.set_defaults(func=compare)

    e = sub.add_parser("evaluate", help="every policy on the same held-out worlds; table + plot",
                       description="Fly each policy on world seeds FIRST..FIRST+WORLDS-1 (< 2**31: "
                                   "never training worlds) and write mean/sd of f2, detections "
                                   "and constraints (per_world.csv, summary.csv/.md/.json, "
                                   "evaluate.png).")
    add_common(e, config="configs/small.yaml", out=None,
               out_help=f"output folder (default: results/evaluate_<config>); {REUSE_HELP}")
    add_worlds(e)
    e.add_argument("--policies",
                   default="ppo:train/checkpoints/ppo_small.zip,gradient,lawnmower,random",
                   help=f"comma-separated policies among {names} (default: %(default)s)")
    add_workers(e)
    add_policy_seed(e)
    e.set_defaults(func=evaluate)
