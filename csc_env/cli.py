"""The ``csc`` command line: one entry point, one sub-command per job.

Sub-commands are registered by the modules that own them (each exposes ``register(sub)``),
and import their heavy dependencies only when run.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# module that owns each group of sub-commands; each has register(subparsers)
_PROVIDERS = (
    "baselines.cli",          # simulate, compare
    "csc_env.optimize.cli",   # optimize, report
    "train.cli",              # train, evaluate
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="csc", description="csc-env: multi-agent cooperative search and coverage (UAV teams)")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _PROVIDERS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):
                continue  # provider not installed in this checkout
            raise
        mod.register(sub)
    return parser


def _version() -> str:
    from . import __version__

    return f"csc-env {__version__}"


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .config import ConfigError

    try:
        rc = args.func(args)
    except ConfigError as exc:
        print(f"csc {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"csc {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
