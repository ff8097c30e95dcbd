"""The core compiles without numba's private ``_nrt`` option too: forced off, the Voronoi kernels
compile as plain kernels and every mission is bit-identical."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from csc_env.core import _jit

MISSIONS = r"""
import json, sys
from csc_env.config import load_config
from csc_env.core import _jit, voronoi
from csc_env.experiment.runner import fly
from csc_env.policy import make_policy
out = []
for seg in (True, False):
    cfg = load_config("small", overrides={"mission.duration_s": 30.0, "mission.segregated": seg})
    rows = fly(cfg, make_policy("gradient", cfg), [0, 1, 2])
    out.append([[r["f2"], r["detected_sighting"], r["g1"], r["g2"]] for r in rows])
opts = voronoi._team_pass.targetoptions
print(json.dumps({"nrt_free": _jit.NRT_FREE, "nrt_option": "_nrt" in opts, "rows": out}))
"""


def _start(tmp_path, force_fallback: bool) -> subprocess.Popen:
    """The missions in a fresh interpreter: with the option (numba's usual cache, compiled by the
    tests before) or forced off (a cache folder of its own, so every kernel compiles again)."""
    env = dict(os.environ)
    env.pop("CSC_ENV_NUMBA_NRT", None)
    if force_fallback:
        env["CSC_ENV_NUMBA_NRT"] = "1"
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "plain")
    return subprocess.Popen([sys.executable, "-c", MISSIONS], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def test_numba_nrt_option_is_detected():
    assert _jit.nrt_option_works() is True  # the numba the project pins has it
    assert _jit.NRT_FREE is True


def test_kernels_compile_and_give_identical_results_without_the_private_option(tmp_path):
    procs = [_start(tmp_path, force_fallback=f) for f in (False, True)]  # side by side
    try:
        normal, plain = (_result(p) for p in procs)
    finally:  # a failure or a timeout leaves none of the two running
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    assert normal["nrt_free"] is True and normal["nrt_option"] is True
    assert plain["nrt_free"] is False and plain["nrt_option"] is False  # really compiled without it
    assert plain["rows"] == normal["rows"]  # bit-identical (JSON keeps every float digit)
