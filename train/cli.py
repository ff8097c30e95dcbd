"""``csc train``: PPO training runs (``csc evaluate`` lives in :mod:`csc_env.commands`).

The flags derive from :class:`train.ppo.Args` (declared once); torch and SB3 load only when the
command runs, and a missing install is one line naming ``pip install "csc-env[rl]"``.
"""

from __future__ import annotations

import sys

from csc_env.cli_args import (add_common, add_dataclass_arguments, check_out, check_range,
                              parse_overrides)

__all__ = ["register"]

#: Upper bound of ``--total-steps`` (10^12 agent-steps: years of training here).
MAX_TOTAL_STEPS = 10 ** 12


def _train(args) -> int:
    from .registry import require_rl

    require_rl("csc train")
    from csc_env.cli_args import dataclass_from_args

    from csc_env.config import ConfigError

    from .ppo import Args, check_run_name, train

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
    from .config import Args

    t = sub.add_parser("train", help="train parameter-sharing PPO (stable-baselines3)",
                       description="Train a PPO policy shared by all UAVs; writes runs/<name>/ "
                                   "(or --out). Needs csc-env[rl].")
    add_common(t, config=None, out=None,
               config_help="training config YAML (default: configs/ppo_small.yaml; not with "
                           "--resume, which keeps the run's own)",
               out_help="run folder (default: RUNS_DIR/NAME); a folder holding another run is "
                        "refused: continue it with --resume or choose another")
    add_dataclass_arguments(t, Args, skip=("config", "out", "progress", "overrides", "log"))
    t.set_defaults(func=_train)
