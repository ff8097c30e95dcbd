"""Shared test setup: Ray's session folders go into pytest's temp dir and are removed after."""

from __future__ import annotations

import os
import shutil

import pytest


@pytest.fixture(scope="session", autouse=True)
def _ray_temp_dir(tmp_path_factory):
    """Point Ray at a folder under pytest's basetemp (RAY_TMPDIR, read by ``ray.init``) instead
    of the system's ``/tmp/ray``; shut Ray down and delete the folder when the session ends."""
    path = tmp_path_factory.mktemp("ray", numbered=False)
    old = os.environ.get("RAY_TMPDIR")
    os.environ["RAY_TMPDIR"] = str(path)
    yield path
    import sys

    if "ray" in sys.modules:
        ray = sys.modules["ray"]
        if ray.is_initialized():
            ray.shutdown()
    if old is None:
        os.environ.pop("RAY_TMPDIR", None)
    else:
        os.environ["RAY_TMPDIR"] = old
    shutil.rmtree(path, ignore_errors=True)
