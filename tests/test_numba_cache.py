"""The compiled kernels' disk cache: a read-only install falls back to the user cache, the
first process that compiles says so on stderr, the next one loads the cache and stays quiet."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import csc_env
from csc_env.core._jit import COMPILE_NOTICE

ROOT = Path(__file__).resolve().parent.parent

FLY = """
import json, sys
import numpy as np
import csc_env
from csc_env.config import load_config
from csc_env.core import Simulation
sim = Simulation(load_config(sys.argv[1]), record=False)
sim.reset()
sim.voronoi_moments()
sim.step(np.zeros((1, sim.n_agents)))
kernels = sim.kernels()
print(json.dumps({
    "package": csc_env.__file__,
    "hits": sum(sum(k.stats.cache_hits.values()) for k in kernels),
    "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels),
}))
"""


def _read_only_copy(dst: Path) -> Path:
    """A copy of the package that numba cannot write its cache beside: every folder without
    write permission and, because root ignores permissions, ``core/__pycache__`` a plain file
    (a folder that cannot be created either way)."""
    pkg = dst / "csc_env"
    shutil.copytree(Path(csc_env.__file__).parent, pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "core" / "__pycache__").write_text("not a folder\n")
    for folder in [pkg, *[p for p in pkg.rglob("*") if p.is_dir()]]:
        folder.chmod(stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP)
    return pkg


def _fly(site: Path, cache_home: Path) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(cache_home), OMP_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", FLY, str(ROOT / "configs" / "small.yaml")],
                          cwd=site, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def test_read_only_install_caches_in_the_user_folder_and_the_second_process_loads_it(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    pkg = _read_only_copy(site)
    cache_home = tmp_path / "user-cache"
    try:
        first, err1 = _fly(site, cache_home)
        assert Path(first["package"]).parent == pkg  # the read-only copy was imported
        assert COMPILE_NOTICE in err1
        assert first["misses"] == 3 and first["hits"] == 0  # compiled: nothing cached yet
        cached = list((cache_home / "numba").rglob("*.nbi"))
        assert any("sensing" in p.name for p in cached), cached
        assert any("voronoi" in p.name for p in cached), cached
        assert not list(pkg.rglob("*.nbi"))

        second, err2 = _fly(site, cache_home)
        assert COMPILE_NOTICE not in err2, err2
        assert second["hits"] == 3 and second["misses"] == 0  # every kernel from the cache
    finally:
        for folder in [pkg, *[p for p in pkg.rglob("*") if p.is_dir()]]:
            folder.chmod(stat.S_IRWXU)
