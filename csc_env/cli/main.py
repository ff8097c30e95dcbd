"""The ``csc`` command line: one entry point, one sub-command per job, one error handler.

Sub-commands are plugged in through the entry-point group ``csc_env.cli.experiments`` (declared in
``pyproject.toml``): each entry point is a ``register(subparsers)`` function
(:mod:`csc_env.cli.experiments`: simulate, compare, evaluate; :mod:`csc_env.cli.optimize`: optimize,
report; :mod:`csc_train.cli`: train). A provider that cannot be imported is an error (its import
error is reported), never a silently missing sub-command. Heavy dependencies load only when a
command runs.

:func:`main` is the one error handler: a :class:`~csc_env.config.ConfigError` (bad argument,
config, file, missing optional dependency) becomes ``csc <command>: <message>`` on stderr with
exit status 2, never a traceback; so does an ``OSError`` (a full disk, a read-only or removed
folder, a path too long: ``csc <command>: <path>: <cause>``, the run folder marked ``failed``
with the reason) and a ``MemoryError``. A warning raised while the command runs is one line,
``csc <command>: warning: <message>``, shown once (:func:`command_warnings`). Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from contextlib import contextmanager
from importlib import metadata  # looked up at call time (tests patch metadata.entry_points)

from csc_env import __version__

from csc_env.config import ConfigError
from csc_env.runs.files import os_error_text
from csc_env.runs.procs import COMMAND_ENV, warning_lines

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
        with command_warnings(args.command):
            rc = args.func(args)
    except ConfigError as exc:
        print(f"csc {args.command}: {_one_line(str(exc), exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a read-only folder, a path too long, a folder gone
        print(f"csc {args.command}: {_one_line(os_error_text(exc), exc)}", file=sys.stderr)
        return 2
    except MemoryError as exc:
        why = f" ({_one_line(str(exc))})" if str(exc) else ""
        print(f"csc {args.command}: out of memory{why}; see the size limits in docs/mission.md",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"csc {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


def _one_line(text: str, exc: "BaseException | None" = None) -> str:
    """``text`` and the exception's notes (``__notes__``) joined into one line."""
    parts = [line.strip() for line in text.splitlines() if line.strip()]
    for note in getattr(exc, "__notes__", None) or ():
        parts += [line.strip() for line in str(note).splitlines() if line.strip()]
    return "; ".join(parts)


@contextmanager
def command_warnings(command: str, stream=None):
    """Within the block, a warning is one line of the command on stderr, once:
    ``csc <command>: warning: <message>`` (a warning of another package names it). The warning
    filters are untouched, so what Python hides by default stays hidden; ``--quiet`` does not
    silence warnings (it drops progress displays and notes only). Pool workers started in the
    block format theirs the same way (:func:`csc_env.runs.procs.warning_lines`)."""
    old = os.environ.get(COMMAND_ENV)
    os.environ[COMMAND_ENV] = command  # inherited by spawned pool workers
    try:
        with warnings.catch_warnings():
            warnings.showwarning = warning_lines(command, stream)
            yield
    finally:
        if old is None:
            os.environ.pop(COMMAND_ENV, None)
        else:
            os.environ[COMMAND_ENV] = old


if __name__ == "__main__":
    sys.exit(main())
