"""``csc`` through its entry point, ``csc_env.cli.main.main``, in the test process.

For error cases found before any work: a subprocess pays for a new interpreter and torch's import
(1.5 to 4 s a case on one core). An exception escaping ``main`` propagates: the test fails on it.
"""

from __future__ import annotations

import contextlib
import io
from typing import NamedTuple


class Result(NamedTuple):
    returncode: int
    stdout: str
    stderr: str


def run_csc(*argv) -> Result:
    """``csc ARGV`` (each argument passed through ``str``), its stdout and stderr captured."""
    from csc_env.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse: usage error (2) or --help (0)
            rc = exc.code if isinstance(exc.code, int) else 2
    return Result(rc, out.getvalue(), err.getvalue())
