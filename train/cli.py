"""``csc train``: training runs with SB3 (``--algo ppo``), BenchMARL (``mappo``, ``ippo``, ...)
or RLlib (``rllib-ppo``), or by behaviour cloning of a scripted teacher (``bc``, picked by the
``algo: bc`` key of ``configs/bc_*.yaml``); ``csc evaluate`` lives in :mod:`csc_env.cli.experiments`.

The flags derive from :class:`csc_train.config.Args` and :class:`csc_train.config.BackendArgs` (declared
once); torch and the RL libraries load only when the command runs, and a missing install is one
line naming the ``pip install`` of its extra.
"""

from __future__ import annotations

import sys
from pathlib import Path

from csc_env.cli.args import (
    add_common,
    add_dataclass_arguments,
    check_out,
    check_range,
    dataclass_from_args,
    parse_overrides,
)
from csc_env.config import ConfigError, read_yaml_file
from csc_env.config.presets import resolve_config
from csc_train.config import ALGOS, BENCHMARL_ALGOS, DEFAULT_CONFIGS, Args, BackendArgs
from csc_train.registry import require_rl

__all__ = ["register"]

#: Upper bound of ``--total-steps`` (10^12 agent-steps: years of training here).
MAX_TOTAL_STEPS = 10 ** 12


def _train_marl(args, algo: str) -> int:
    """``--algo`` a BenchMARL algorithm or ``rllib-ppo``."""
    # each back end's module when its command runs (the parser stays light)
    from csc_train.marl.benchmarl_run import BenchMARLArgs, train_benchmarl
    from csc_train.rllib.rllib_run import RLlibArgs, train_rllib

    sb3_only = [f for f, v in (("--total-steps", args.total_steps), ("--resume", args.resume),
                               ("--adapter", args.adapter), ("--out", args.out),
                               ("--set", args.set)) if v]
    if sb3_only:
        raise ConfigError(f"{', '.join(sb3_only)} apply to --algo ppo (SB3) only; "
                          f"with --algo {algo} use --config, --seed, --max-iters, --name, --runs-dir")
    if args.max_iters is not None:
        check_range("--max-iters", args.max_iters, 1)
    if args.seed is not None:
        check_range("--seed", args.seed, 0)
    check_out(args.runs_dir, "--runs-dir")
    if algo in BENCHMARL_ALGOS:
        exp = train_benchmarl(BenchMARLArgs(
            config=args.config, algo=algo, seed=args.seed, max_iters=args.max_iters,
            name=args.name, runs_dir=args.runs_dir, progress=not args.quiet))
        print(f"csc train: {exp.total_frames} frames ({algo}, BenchMARL); run folder "
              f"{exp.folder_name} (checkpoints/, evaluations.csv, csv and tensorboard logs); "
              f"policy spec benchmarl:{exp.folder_name}")
        return 0

    res = train_rllib(RLlibArgs(
        config=args.config, seed=args.seed, max_iters=args.max_iters, name=args.name,
        runs_dir=args.runs_dir, address=args.address))
    print(f"csc train: {res.env_steps} env steps (RLlib PPO, {res.n_env_runners} env runners); "
          f"run folder {res.run_dir}; policy spec rllib:{res.checkpoint}")
    return 0


def _config_algo(source: str) -> "str | None":
    """The top-level ``algo`` key of a run config (``configs/bc_*.yaml`` name theirs), or None."""
    try:
        tree = read_yaml_file(resolve_config(source))
    except ConfigError:
        return None  # the backend's loader reports it, in one line
    return tree.get("algo") if isinstance(tree, dict) else None


def _refuse_flags(args, algo: str, flags, use: str) -> None:
    """One line naming the given ``flags`` set on the command line, which ``--algo algo`` does
    not take (``use``: the flags it does)."""
    given = [f for f in flags if getattr(args, f[2:].replace("-", "_")) is not None]
    if given:
        raise ConfigError(f"{', '.join(given)} do not apply to --algo {algo}; use {use}")


def _new_run_folder(args, default_name: str) -> Path:
    """The folder of a new bc / es run: ``--out``, else ``RUNS_DIR/NAME`` (``--name``, else
    ``default_name``); the name and the folder are checked before any work."""
    if args.name is not None:
        from csc_train.sb3.ppo import check_run_name  # torch: only for a training run

        check_run_name(args.name)
    if args.out is not None:
        check_out(args.out)
        return Path(args.out)
    check_out(args.runs_dir, "--runs-dir")
    return Path(args.runs_dir) / (args.name or default_name)


def _train_bc(args) -> int:
    """``--algo bc``: behaviour cloning + DAgger (train/imitation.py), one run folder."""
    from csc_train.bc.config import load_bc_config  # the back end's module when its command runs

    _refuse_flags(args, "bc", ("--total-steps", "--resume", "--adapter", "--max-iters", "--address"),
                  "--config, --seed, --set, --name, --runs-dir, --out")

    require_rl("csc train --algo bc")
    from csc_train.bc.imitation import train_bc_run  # torch: only for a bc run

    over = parse_overrides(args.set) or {}
    if args.seed is not None:
        check_range("--seed", args.seed, 0)
        over["seed"] = int(args.seed)
    bc = load_bc_config(args.config, overrides=over)
    run = _new_run_folder(args, f"bc_{Path(args.config).stem}_s{bc.seed}")
    model = train_bc_run(bc, run, progress=not args.quiet)
    print(f"csc train: behaviour cloning of {bc.teacher}, {bc.dagger_rounds} DAgger rounds; run "
          f"folder {run} (final.zip, final.json, evaluations.csv); policy spec "
          f"ppo:{model.csc_run_dir / 'final.zip'}")
    return 0


def _resumed_algo(run: str) -> "str | None":
    """``es`` if the run folder ``run`` holds an ES run's config.yaml (so ``--resume`` alone
    picks the trainer), else None."""
    saved = Path(run) / "config.yaml"
    try:
        tree = read_yaml_file(saved, "run config") if saved.is_file() else None
    except ConfigError:
        return None
    return "es" if isinstance(tree, dict) and set(tree) == {"es"} else None


def _train_es(args) -> int:
    """``--algo es``: evolution strategies on f2 from a checkpoint (train/es), one run folder;
    ``--resume RUN`` continues it from its ``state.pt`` with its own ``config.yaml``."""
    from csc_train.es.config import load_es_config  # the back end's module when its command runs

    _refuse_flags(args, "es", ("--total-steps", "--adapter", "--max-iters", "--address"),
                  "--config, --seed, --set, --name, --runs-dir, --out, --resume")
    require_rl("csc train --algo es")
    over = parse_overrides(args.set) or {}
    if args.seed is not None:
        check_range("--seed", args.seed, 0, 2 ** 32 - 1)
        over["seed"] = int(args.seed)
    if args.resume is not None:
        changed = sorted(set(over) - {"iterations"})
        if args.config is not None or changed:
            what = f"--config {args.config}" if args.config is not None else ", ".join(changed)
            raise ConfigError(f"--resume continues a run with its own saved config.yaml; {what} "
                              "cannot change it (only --set iterations=N, to run longer; start a "
                              "new run instead)")
        run = Path(args.resume)
        saved = run / "config.yaml"
        if not saved.is_file():
            raise ConfigError(f"--resume {run}: no config.yaml there (not an es run folder)")
        tree = read_yaml_file(saved, "es run config")
        if not isinstance(tree, dict) or not isinstance(tree.get("es"), dict):
            raise ConfigError(f"{saved}: not an es run config (no es: section)")
        es = load_es_config(tree["es"], overrides=over)
    else:
        if args.config is None:
            args.config = DEFAULT_CONFIGS["es"]
        es = load_es_config(args.config, overrides=over)
        run = _new_run_folder(args, f"es_{Path(args.config).stem}_s{es.seed}")
    from csc_train.es.search import train_es_run  # torch: only for an es run

    model = train_es_run(es, run, progress=not args.quiet, resume=args.resume is not None,
                         log=lambda s: print(s, file=sys.stderr))
    print(f"csc train: evolution strategies from {es.init}, {es.iterations} iterations; run "
          f"folder {run} (final.zip, best.zip, evaluations.csv, state.pt); policy spec "
          f"ppo:{model.csc_run_dir / 'final.zip'}")
    return 0


def _train(args) -> int:
    named = _config_algo(args.config) if args.config is not None else None
    if named is not None and named not in ALGOS:
        raise ConfigError(f"{args.config}: algo: unknown {named!r}; choose from {', '.join(ALGOS)}")
    if args.algo is not None and named is not None and named != args.algo:
        raise ConfigError(f"--algo {args.algo} contradicts {args.config}, which names algo: {named}")
    if named is None and args.config is None and args.resume is not None:
        named = _resumed_algo(args.resume)
    algo = args.algo or named or "ppo"
    if algo == "bc":
        if args.config is None:
            args.config = DEFAULT_CONFIGS[algo]
        return _train_bc(args)
    if algo == "es":
        return _train_es(args)
    if algo != "ppo":
        if args.config is None:  # each backend's own default run config
            args.config = DEFAULT_CONFIGS[algo]
        return _train_marl(args, algo)
    if args.address is not None or args.max_iters is not None:
        raise ConfigError("--address and --max-iters apply to --algo rllib-ppo and the BenchMARL "
                          "algorithms only")

    require_rl("csc train")
    from csc_train.sb3.ppo import Args, check_run_name, train  # torch: only for a ppo run

    if args.total_steps is not None:
        check_range("--total-steps", args.total_steps, 1, MAX_TOTAL_STEPS)
    if args.seed is not None:
        check_range("--seed", args.seed, 0, 2 ** 32 - 1)  # torch/numpy seeds
    if args.resume is not None and args.config is not None:
        raise ConfigError(f"--resume continues a run with its own saved config.yaml; --config "
                          f"{args.config} cannot change it (start a new run with --name instead)")
    if args.name is not None:
        check_run_name(args.name)
    if args.out is not None:
        check_out(args.out)
    else:
        check_out(args.runs_dir, "--runs-dir")
    a = dataclass_from_args(Args, args, progress=not args.quiet,
                            overrides=parse_overrides(args.set) or None,
                            log=(lambda s: None) if args.quiet else
                            (lambda s: print(s, file=sys.stderr)))
    model = train(a)
    print(f"csc train: {model.num_timesteps} agent-steps; run folder {model.csc_run_dir} "
          f"(best.zip, final.zip, evaluations.csv, tb/)")
    return 0


def register(sub) -> None:
    """Add the ``train`` sub-command to the ``csc`` parser."""

    t = sub.add_parser("train", help="train a policy shared by all UAVs (SB3 PPO, BenchMARL, RLlib)",
                       description="Train a policy shared by all UAVs; writes runs/<name>/ (or --out "
                                   "with --algo ppo). --algo ppo needs csc-env[rl], the BenchMARL "
                                   "algorithms csc-env[marl], rllib-ppo csc-env[rllib].")
    add_common(t, config=None, out=None,
               config_help="training config (default by --algo: configs/ppo_small.yaml, "
                           "configs/benchmarl_small.yaml, configs/rllib_small.yaml, "
                           "configs/bc_small.yaml; not with --resume, which keeps the run's own)",
               out_help="run folder (default: RUNS_DIR/NAME; --algo ppo and bc only); a folder "
                        "holding another run is refused: continue it with --resume or choose another")
    add_dataclass_arguments(t, BackendArgs)
    add_dataclass_arguments(t, Args, skip=("config", "out", "progress", "overrides", "log"))
    t.set_defaults(func=_train)
