"""The shared vocabulary of the ``csc`` sub-commands: one definition per flag.

Every sub-command that produces results takes ``--config``, ``--set KEY=VALUE`` (repeatable),
``--out`` and ``--quiet`` (:func:`add_common`); ``--workers`` wherever it parallelises
(:func:`add_workers`, default :data:`DEFAULT_WORKERS` everywhere) and ``--worlds`` /
``--first-world`` wherever it flies many worlds (:func:`add_worlds`). The same name means the
same thing, default included. :func:`check_out` validates an output folder before any
computation; :func:`parse_overrides` turns ``--set`` items into a dict (a malformed item or YAML
value is a one-line :class:`~csc_env.config.ConfigError`). :func:`add_dataclass_arguments`
derives argparse flags from a typed dataclass, so typed arguments are declared once.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from pathlib import Path
from typing import Optional, Sequence

import yaml

from csc_env.config import ConfigError
from csc_env.runs.files import os_error_text, with_path
from csc_env.runs.folders import check_out_dir

__all__ = ["add_common", "add_workers", "add_worlds", "add_policy_seed", "parse_overrides",
           "check_out", "check_range", "world_seeds", "add_dataclass_arguments",
           "DEFAULT_WORKERS", "SHARED_FLAGS", "progress_enabled"]

#: Default of ``--workers`` in every sub-command (capped at the tasks and CPUs when run).
DEFAULT_WORKERS = 1

#: Upper bounds of ``--worlds`` and of any seed flag (a seed must fit numpy's 64-bit seeds).
MAX_WORLDS = 1_000_000
MAX_SEED = 2 ** 62

#: Flags every results-producing sub-command has.
SHARED_FLAGS = ("--config", "--set", "--out", "--quiet")


class _Formatter(argparse.HelpFormatter):
    """Help text as written (a default is shown only where the help says ``%(default)s``)."""


def add_common(p: argparse.ArgumentParser, *, config: Optional[str], out: Optional[str],
               config_help: str = "YAML config", out_help: str = "output folder") -> None:
    """``--config``, ``--set``, ``--out``, ``--quiet`` (and the hidden alias ``--no-progress``)."""
    p.add_argument("--config", default=config,
                   help=f"{config_help} (default: %(default)s)" if config else config_help)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", default=None,
                   help="config override, dotted path (repeatable), e.g. uav.altitude_m=800")
    p.add_argument("--out", default=out,
                   help=f"{out_help} (default: %(default)s)" if out else out_help)
    p.add_argument("--quiet", action="store_true",
                   help="no progress display or notes (warnings and errors are still shown)")
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)


def add_workers(p: argparse.ArgumentParser, what: str = "processes") -> None:
    """``--workers N``: the same flag and default everywhere."""
    p.add_argument("--workers", type=int, default=DEFAULT_WORKERS,
                   help=f"{what}, capped at the tasks and CPUs (default: %(default)s)")


def add_worlds(p: argparse.ArgumentParser, worlds: int = 30) -> None:
    """``--worlds W --first-world F``: world seeds F..F+W-1."""
    p.add_argument("--worlds", type=int, default=worlds,
                   help="number of world seeds (default: %(default)s)")
    p.add_argument("--first-world", type=int, default=0,
                   help="first world seed (default: %(default)s)")


def add_policy_seed(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy-seed", type=int, default=0,
                   help="seed of the policies' own randomness (default: %(default)s)")


def progress_enabled(args) -> bool:
    return not getattr(args, "quiet", False)


def parse_overrides(items: Optional[Sequence[str]]) -> dict:
    """``["a.b=1", ...]`` -> ``{"a.b": 1}`` (values parsed as YAML).

    Raises:
        ConfigError: an item without ``=`` or a key, or a value that is not valid YAML.
    """

    out = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. uav.altitude_m=800")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            first = str(exc).strip().splitlines()[0]
            raise ConfigError(f"--set {key.strip()}: cannot parse value {value!r} ({first})") from None
    return out


def check_range(flag: str, value: int, lo: int = 0, hi: Optional[int] = None) -> int:
    """``value`` within ``[lo, hi]`` or a one-line :class:`ConfigError` naming ``flag``."""
    if value < lo:
        raise ConfigError(f"{flag} must be >= {lo}, got {value}")
    if hi is not None and value > hi:
        raise ConfigError(f"{flag} must be <= {hi}, got {value}")
    return value


def world_seeds(args, hi: Optional[int] = None) -> list:
    """The world seeds of ``--worlds`` / ``--first-world`` (validated)."""
    check_range("--worlds", args.worlds, 1, MAX_WORLDS)
    check_range("--first-world", args.first_world, 0, MAX_SEED)
    if hi is not None and args.first_world + args.worlds > hi:
        raise ConfigError(f"world seeds {args.first_world}..{args.first_world + args.worlds - 1} "
                          f"must lie in [0, {hi})")
    return list(range(args.first_world, args.first_world + args.worlds))


def check_out(path: "str | Path", flag: str = "--out") -> Path:
    """An output folder that can be written: not a file, not inside a file, writable.

    Probed for real (:func:`csc_env.runs.folders.check_out_dir`: the folder is created and a file
    written in it, so it holds for root and read-only mounts too); folders this check created
    are removed again, so a command refused later leaves nothing behind. Raises a one-line
    :class:`ConfigError` naming ``flag`` otherwise.
    """

    if str(path).strip() == "":
        raise ConfigError(f"{flag}: give a folder, not an empty string")
    try:
        return _check_out(Path(path), flag)
    except OSError as exc:  # a path too long, a folder we may not look into, ...
        raise ConfigError(f"{flag} {os_error_text(with_path(exc, path))}") from None


def _check_out(p: Path, flag: str) -> Path:
    if flag != "--runs-dir":  # an output folder becomes a run's own: its old results are replaced
        r = p.expanduser().resolve()
        if r == Path(r.anchor) or r == Path.home().resolve():
            raise ConfigError(f"{flag} {p}: refusing to use {r} itself as a results folder; "
                              f"name a folder inside it (e.g. {r / 'results'})")
    missing = []
    probe = p
    while not probe.exists() and not probe.is_symlink():
        missing.append(probe)
        if probe.parent == probe:
            break
        probe = probe.parent
    if missing and probe.exists() and not probe.is_dir():
        raise ConfigError(f"{flag} {p}: {probe} is not a folder, cannot create {p}")
    try:
        check_out_dir(p, flag=flag, create=True)
    finally:
        for d in missing:  # innermost first
            try:
                d.rmdir()
            except OSError:
                break
    return p


# ----------------------------------------------------------------------------- dataclasses
def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_dataclass_arguments(p: argparse.ArgumentParser, cls, *, skip: Sequence[str] = (),
                            invert: Optional[dict] = None) -> None:
    """One flag per field of dataclass ``cls`` (help from ``field(metadata={"help": ...})``).

    Types ``int``, ``float``, ``str`` and ``Optional`` of them; ``bool`` fields defaulting to True
    are exposed as the flag named in ``invert`` (e.g. ``{"progress": "--quiet"}``), others as
    ``--name`` store_true. ``choices`` in the metadata restricts a value.
    """
    invert = invert or {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        help_ = f.metadata.get("help", "")
        default = f.default if f.default is not dataclasses.MISSING else None
        tp = hints[f.name]
        args = typing.get_args(tp)
        if typing.get_origin(tp) is typing.Union and type(None) in args:
            tp = next(a for a in args if a is not type(None))
        if tp is bool:
            if f.name in invert:
                p.add_argument(invert[f.name], dest=f.name, action="store_false", help=help_)
            else:
                p.add_argument(_flag(f.name), dest=f.name, action="store_true", help=help_)
            continue
        if default is not None:
            help_ = f"{help_} (default: %(default)s)"
        p.add_argument(_flag(f.name), dest=f.name, type=tp, default=default,
                       choices=f.metadata.get("choices"), metavar=f.metadata.get("metavar"),
                       help=help_)


def dataclass_from_args(cls, args, **extra):
    """An instance of ``cls`` from the parsed ``args`` (fields by name) and ``extra``."""
    kw = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}
    kw.update(extra)
    return cls(**kw)
