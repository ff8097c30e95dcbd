"""``csc optimize`` and ``csc report`` (registered into the ``csc`` command by :func:`register`)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from csc_env.cli.args import add_common, add_workers, check_out, check_range, parse_overrides
from csc_env.config import ConfigError, load_config
from csc_env.config.limits import check_size
from csc_env.runs.folders import open_finished_run
from csc_env.runs.procs import usable_cpus

__all__ = ["register"]

EXECUTOR_HELP = ("where designs are evaluated: process (a pool of --workers spawned processes, "
                 "one thread each), serial (this process) or ray (Ray tasks; needs "
                 "csc-env[ray]); results are identical (default: %(default)s)")


def _cmd_optimize(args: argparse.Namespace) -> int:
    from csc_env.optimize.run import optimize  # pymoo and scipy: loaded when the command runs

    overrides = parse_overrides(args.set)
    for flag, key in (("population", "optimizer.population"), ("seed", "optimizer.seed"),
                      ("policy", "optimizer.policy")):
        if getattr(args, flag) is not None:
            overrides[key] = getattr(args, flag)
    check_range("--workers", args.workers, 1)
    if args.out is not None:
        check_out(args.out)  # before anything else ("" is refused, not read as ".")
    if args.resume is not None:
        if overrides:
            raise ConfigError("--resume keeps the run's own settings: drop --set/--population/"
                              "--seed/--policy (--generations may extend the run)")
        if args.out is not None and Path(args.out) != Path(args.resume):
            raise ConfigError("--resume writes into the resumed run's folder: drop --out")
        cfg = load_config(args.config) if args.config is not None else None
        out = check_out(args.resume, "--resume")
    else:
        if args.generations is not None:
            overrides["optimizer.generations"] = args.generations
        if args.config is None:
            raise ConfigError("--config is required for a new run (or --resume DIR)")
        cfg = load_config(args.config, overrides=overrides)
        out = Path(args.out) if args.out is not None else Path("runs") / "optimize" / (
            f"{Path(args.config).stem}-seed{cfg.optimizer.seed}-{time.strftime('%Y%m%d-%H%M%S')}")
        check_out(out)
    if cfg is not None:
        _check_optimizer_size(cfg, args)
    optimize(cfg, out, executor=args.executor, workers=args.workers, address=args.address,
             resume=args.resume is not None,
             generations=args.generations if args.resume is not None else None,
             progress=not args.quiet)
    return 0


def _check_optimizer_size(cfg, args) -> None:
    """Refuse a search that cannot fit in memory, before any folder is taken: each evaluation
    process flies one design on all its seeds in one batch (the re-evaluation on
    ``optimizer.reeval_seeds``), with up to ``4 x bounds.team_size[1]`` UAVs."""
    o = cfg.optimizer
    local = args.executor == "process" or (args.executor == "ray" and not args.address)
    processes = max(1, min(args.workers, usable_cpus(), o.population)) if local else 1
    check_size(cfg, what="the search", copies=max(o.seeds_per_individual, o.reeval_seeds),
               processes=processes, agents=max(cfg.n_agents, 4 * cfg.bounds.team_size[1]),
               copies_name="seeds per design (optimizer.seeds_per_individual / reeval_seeds)",
               processes_name="processes (--workers)")


def _cmd_report(args: argparse.Namespace) -> int:
    from csc_env.optimize.report import default_out, report  # pymoo, scipy: when the command runs

    run = Path(args.run_dir)
    if args.agents is not None:
        check_range("--agents", args.agents, 1)
    out = check_out(args.out if args.out else default_out(run, args.agents))
    # refuse an unfinished, failed, interrupted, killed or stale run before anything else
    open_finished_run(run, kind="optimize", needs=("pareto.json", "config.yaml"))
    overrides = parse_overrides(args.set)
    cfg = load_config(args.config or run / "config.yaml", overrides=overrides) \
        if (args.config or overrides) else None
    res = report(run, agents=args.agents, out_dir=out, gif=args.gif, cfg=cfg)
    p = res["point"]
    s, n = res["segregated"]["over_reeval_seeds"], res["not_segregated"]["over_reeval_seeds"]
    print(f"{p['f1']} agents: f2 segregated {s['f2']:.4f} ± {s['f2_sd']:.4f}, "
          f"not segregated {n['f2']:.4f} ± {n['f2_sd']:.4f}")
    if not args.quiet:
        print(f"wrote {out}/report.json, report.md and {len(res['figures'])} figures: "
              + ", ".join(Path(f).name for f in res["figures"]))
    return 0


def register(sub) -> None:
    """Add the ``optimize`` and ``report`` sub-commands to the ``csc`` parser."""
    p = sub.add_parser("optimize", help="NSGA-II mission segregation (the paper's outer loop)",
                       description="NSGA-II over the eight design variables (docs/model.md §8, docs/optimize.md), with "
                                   "a checkpoint every generation and a results folder.")
    add_common(p, config=None, out=None, config_help="YAML config, e.g. configs/paper_nsga2.yaml",
               out_help="output folder (default: runs/optimize/<config>-seed<S>-<time>); a "
                        "folder holding a run is refused: continue it with --resume")
    add_workers(p, what="evaluation processes (or CPUs of a local Ray instance)")
    p.add_argument("--executor", choices=("process", "ray", "serial"), default="process",
                   help=EXECUTOR_HELP)
    p.add_argument("--address", help="join this Ray cluster (with --executor ray), e.g. auto")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    p.add_argument("--generations", type=int,
                   help="override optimizer.generations (with --resume: extend the run to this many)")
    p.add_argument("--population", type=int, help="override optimizer.population")
    p.add_argument("--seed", type=int, help="override optimizer.seed")
    p.add_argument("--policy", help="override optimizer.policy (any registered policy spec)")
    p.set_defaults(func=_cmd_optimize)

    r = sub.add_parser("report", help="re-fly a design of a finished optimize run, segregated and not",
                       description="Pick a non-dominated design (by agent budget) from a finished run, "
                                   "fly it segregated and not, write mission figures and metrics.")
    r.add_argument("run_dir", help="folder of a finished csc optimize run")
    add_common(r, config=None, out=None, config_help="config to fly (default: RUN_DIR/config.yaml)",
               out_help="output folder (default: RUN_DIR/report_<N>agents for --agents N, "
                        "else RUN_DIR/report_best); a previous report there is replaced")
    r.add_argument("--agents", type=int, help="agent budget N: the front design with the most agents <= N "
                                              "(default: the design with the best f2)")
    r.add_argument("--gif", action="store_true", help="also write an animation")
    r.set_defaults(func=_cmd_report)
