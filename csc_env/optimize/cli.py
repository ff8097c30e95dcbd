"""``csc optimize`` and ``csc report`` (registered into the ``csc`` command by :func:`register`)."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

__all__ = ["register"]


def _parse_set(items) -> dict:
    import yaml

    from ..config import ConfigError

    out = {}
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. optimizer.seeds_per_individual=3")
        out[key.strip()] = yaml.safe_load(val)
    return out


def _cmd_optimize(args: argparse.Namespace) -> int:
    from ..config import ConfigError, load_config
    from .run import optimize

    overrides = _parse_set(args.set)
    for flag, key in (("population", "optimizer.population"), ("seed", "optimizer.seed"),
                      ("policy", "optimizer.policy")):
        if getattr(args, flag) is not None:
            overrides[key] = getattr(args, flag)
    if args.resume:
        if overrides:
            raise ConfigError("--resume keeps the run's own settings: drop --set/--population/"
                              "--seed/--policy (--generations may extend the run)")
        if args.out and Path(args.out) != Path(args.resume):
            raise ConfigError("--resume writes into the resumed run's folder: drop --out")
        cfg = load_config(args.config) if args.config else None
        out = Path(args.resume)
    else:
        if args.generations is not None:
            overrides["optimizer.generations"] = args.generations
        if not args.config:
            raise ConfigError("--config is required for a new run (or --resume DIR)")
        cfg = load_config(args.config, overrides=overrides)
        out = Path(args.out) if args.out else Path("runs") / "optimize" / (
            f"{Path(args.config).stem}-seed{cfg.optimizer.seed}-{time.strftime('%Y%m%d-%H%M%S')}")
    optimize(cfg, out, executor=args.executor, workers=args.workers, address=args.address,
             resume=bool(args.resume), generations=args.generations if args.resume else None,
             progress=not args.no_progress)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .report import report

    res = report(args.run_dir, agents=args.agents, out_dir=args.out, gif=args.gif)
    p = res["point"]
    s, n = res["segregated"]["over_reeval_seeds"], res["not_segregated"]["over_reeval_seeds"]
    print(f"{p['f1']} agents: f2 segregated {s['f2']:.4f} ± {s['f2_sd']:.4f}, "
          f"not segregated {n['f2']:.4f} ± {n['f2_sd']:.4f}; figures: {len(res['figures'])} files")
    return 0


def register(sub) -> None:
    """Add the ``optimize`` and ``report`` sub-commands to the ``csc`` parser."""
    p = sub.add_parser("optimize", help="NSGA-II mission segregation (the paper's outer loop)",
                       description="NSGA-II over the eight design variables (docs/model.md §8), with a "
                                   "checkpoint every generation and a results folder.")
    p.add_argument("--config", help="YAML config, e.g. configs/paper_nsga2.yaml")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="evaluation processes (or CPUs of a local Ray instance); default %(default)s")
    p.add_argument("--executor", choices=("process", "ray", "serial"), default="process")
    p.add_argument("--address", help="join this Ray cluster (with --executor ray), e.g. auto")
    p.add_argument("--out", help="output folder (default runs/optimize/<config>-seed<S>-<time>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    p.add_argument("--generations", type=int,
                   help="override optimizer.generations (with --resume: extend the run to this many)")
    p.add_argument("--population", type=int, help="override optimizer.population")
    p.add_argument("--seed", type=int, help="override optimizer.seed")
    p.add_argument("--policy", help="override optimizer.policy (gradient | lawnmower | random | ppo:PATH)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="any config override, e.g. --set optimizer.seeds_per_individual=3")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_optimize)

    r = sub.add_parser("report", help="re-fly a design of a finished optimize run, segregated and not",
                       description="Pick a non-dominated design (by agent budget) from a finished run, "
                                   "fly it segregated and not, write mission figures and metrics.")
    r.add_argument("run_dir", help="folder of a finished csc optimize run")
    r.add_argument("--agents", type=int, help="agent budget N: the front design with the most agents <= N "
                                              "(default: the design with the best f2)")
    r.add_argument("--out", help="output folder (default RUN_DIR/report_<N>agents)")
    r.add_argument("--gif", action="store_true", help="also write an animation")
    r.set_defaults(func=_cmd_report)
