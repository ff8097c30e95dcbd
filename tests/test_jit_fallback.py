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


def _run(tmp_path, force_fallback: bool) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / ("plain" if force_fallback else "nrt")))
    env.pop("CSC_ENV_NUMBA_NRT", None)
    if force_fallback:
        env["CSC_ENV_NUMBA_NRT"] = "1"
    r = subprocess.run([sys.executable, "-c", MISSIONS], env=env, capture_output=True, text=True,
                       timeout=600, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_numba_nrt_option_is_detected():
    assert _jit.nrt_option_works() is True  # the numba the project pins has it
    assert _jit.NRT_FREE is True


def test_kernels_compile_and_give_identical_results_without_the_private_option(tmp_path):
    normal = _run(tmp_path, force_fallback=False)
    plain = _run(tmp_path, force_fallback=True)
    assert normal["nrt_free"] is True and normal["nrt_option"] is True
    assert plain["nrt_free"] is False and plain["nrt_option"] is False  # really compiled without it
    assert plain["rows"] == normal["rows"]  # bit-identical (JSON keeps every float digit)
