"""The ``csc`` command line: one entry point, one sub-command per job, one error handler.

Sub-commands are plugged in through the entry-point group ``csc_env.cli.experiments`` (declared in
``pyproject.toml``): each entry point is a ``register(subparsers)`` function
(:mod:`csc_env.cli.experiments`: simulate, compare, evaluate; :mod:`csc_env.cli.optimize`: optimize,
report; :mod:`csc_train.cli`: train). A provider that cannot be imported is an error (its import
error is reported), never a silently missing sub-command. Heavy dependencies load only when a
command runs.

:func:`main` is the one error handler: a :class:`~csc_env.config.ConfigError` (bad argument,
config, file, missing optional dependency) becomes ``csc <command>: <message>`` on stderr with
exit status 2, never a traceback; Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata  # looked up at call time (tests patch metadata.entry_points)

from csc_env import __version__
from csc_env.config import ConfigError

__all__ = ["build_parser", "main", "COMMAND_ENTRY_POINT_GROUP", "CommandLoadError"]

#: Entry-point group of the sub-command providers.
COMMAND_ENTRY_POINT_GROUP = "csc_env.commands"


class CommandLoadError(RuntimeError):
    """A sub-command provider could not be imported."""


def _providers():
    eps = sorted(metadata.entry_points(group=COMMAND_ENTRY_POINT_GROUP), key=lambda e: e.name)
    if not eps:
        raise CommandLoadError(f"no csc sub-commands registered (entry-point group "
                               f"{COMMAND_ENTRY_POINT_GROUP!r}): reinstall csc-env "
                               "(pip install -e .)")
    return eps


def build_parser() -> argparse.ArgumentParser:
    """The ``csc`` parser with every registered sub-command.

    Raises:
        CommandLoadError: a provider's module fails to import (the message names it and why).
    """
    parser = argparse.ArgumentParser(
        prog="csc", description="csc-env: multi-agent cooperative search and coverage (UAV teams)")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for ep in _providers():
        try:
            register = ep.load()
        except Exception as exc:  # an import error of a provider must be seen, not skipped
            raise CommandLoadError(f"cannot load csc sub-commands {ep.name!r} ({ep.value}): "
                                   f"{type(exc).__name__}: {exc}") from exc
        register(sub)
    return parser


def subcommand_parsers(parser: argparse.ArgumentParser) -> dict:
    """``{name: parser}`` of every sub-command of the ``csc`` parser."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _version() -> str:
    return f"csc-env {__version__}"


def main(argv=None) -> int:
    """Run ``csc`` with ``argv``; returns the exit status (2 for any project error)."""

    try:
        parser = build_parser()
    except CommandLoadError as exc:
        print(f"csc: {exc}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except ConfigError as exc:
        msg = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"csc {args.command}: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"csc {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
