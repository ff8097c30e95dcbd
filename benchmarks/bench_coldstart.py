"""Cold start: what a user waits for on the first commands after install (issue 11).

Each measurement runs in a fresh Python process with ``NUMBA_CACHE_DIR`` pointing to a new
empty temporary folder (cold: numba compiles every kernel it runs), then again in a fresh
process on the same folder (warm: the kernels load from the cache):

* ``import``: ``import csc_env`` (and numba, numpy, pydantic under it);
* ``first reset``: import, load ``configs/paper.yaml``, build a :class:`Simulation`, reset;
* ``first mission``: import, then the first paper mission (Table 4 design, gradient policy,
  ``run_missions``); the mission alone is timed inside the process as well;
* ``kernels``: one process on a cold cache calling each kernel for the first time, in turn
  (the per-kernel compile breakdown; rng and footprint helpers are inlined into their callers);
* ``optimize``: ``csc optimize --config configs/tiny_nsga2.yaml --workers 2 --out TMP`` (the
  two spawned workers on one cache folder), and the same after ``csc_env.core.warmup(cfg)``
  in the parent process (what the optimiser does once it calls it before starting its pool).

Wall seconds and CPU seconds (user + sys of the process and its children) are both shown:
on a shared machine the wall time grows with the load, the CPU time much less.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_coldstart.py [--json out.json] [--skip-optimize]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

IMPORT = "import csc_env, csc_env.core"

RESET = """
from csc_env.config import load_config
from csc_env.core import Simulation
cfg = load_config({paper!r})
Simulation(cfg).reset()
"""

MISSION = """
import json, time
t0 = time.perf_counter()
from csc_baselines import make_policy
from csc_env.config import load_config
from csc_env.experiment.missions import run_missions
cfg = load_config({paper!r})
t1 = time.perf_counter()
res = run_missions(cfg, make_policy("gradient", cfg))
t2 = time.perf_counter()
print("RESULT", json.dumps({{"imports_s": t1 - t0, "mission_s": t2 - t1}}))
"""

KERNELS = """
import json, time
import numpy as np
from csc_env.config import load_config
from csc_env.core import Simulation
from csc_env.core import kinematics, sensing, voronoi
cfg = load_config({paper!r})
sim = Simulation(cfg)
sim.reset()
lay, g = sim.layout, sim.grid
B, N = sim.batch, sim.n_agents
out = {{}}

def first_call(name, fn, *args):
    t0, c0 = time.perf_counter(), time.process_time()
    fn(*args)
    out[name] = [time.perf_counter() - t0, time.process_time() - c0]

first_call("unicycle_step", kinematics.unicycle_step, sim.pos, sim.heading, sim.speed,
           np.zeros((B, N)), sim.dt, sim._umax, g.width, g.height, sim._reflect,
           np.empty_like(sim.pos), np.empty_like(sim.heading), np.empty((B, N), dtype=bool))
first_call("sense_shared", sensing.sense_shared, 1, sim.keys, sim.pos, lay.team_of_agent,
           lay.rects, g.dx, g.dy, sim.footprint_radius ** 2, sim.target_id, sim.p, sim.q,
           sim.inc_hit, sim.inc_miss, sim._scale, sim.k_phi, sim.log_odds[:, 0],
           sim.phi[:, 0], sim.team_phi_sum, sim.first_sight, sim.looks)
first_call("voronoi_mass_centroid", voronoi.voronoi_mass_centroid, sim.pos, sim.phi,
           sim.map_of_agent, sim.team_members, lay.team_sizes, lay.rects, g.dx, g.dy,
           np.empty((B, N)), np.empty((B, N, 2)))
first_call("sense_per_agent (finite range)", sensing.sense_per_agent, 1, sim.keys, sim.pos,
           lay.team_of_agent, lay.rects, g.dx, g.dy, sim.footprint_radius ** 2, sim.target_id,
           sim.p, sim.q, sim.inc_hit, sim.inc_miss, np.zeros((B, N, g.ny, g.nx)),
           sim.first_sight, sim.looks)
first_call("voronoi_owner (figures)", voronoi.voronoi_owner, sim.pos, sim.team_members,
           lay.team_sizes, lay.rects, g.dx, g.dy, -np.ones((B, g.ny, g.nx), dtype=np.int64))
from csc_env.envs.observation import ObservationBuilder
builder = ObservationBuilder(sim, cfg.env, speed_max=cfg.bounds.speed_m_s[1])
first_call("observations (env, RL)", builder.build)
print("RESULT", json.dumps(out))
"""


def run(code_or_argv, cache_dir: str) -> dict:
    """Run Python code (str) or a command (list) in a fresh process on ``cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, OMP_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    argv = [sys.executable, "-c", code_or_argv] if isinstance(code_or_argv, str) else code_or_argv
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=os.environ.get("CSC_BENCH_CWD", ROOT), env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{argv[:3]} failed:\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    result = {"wall_s": wall, "cpu_s": cpu,
              "compile_notice": "compiling numba kernels" in proc.stderr}
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            result["inner"] = json.loads(line[len("RESULT "):])
    return result


def cold_then_warm(code_or_argv) -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory(prefix="csc-numba-") as cache:
        return run(code_or_argv, cache), run(code_or_argv, cache)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--skip-optimize", action="store_true")
    ap.add_argument("--skip-kernels", action="store_true",
                    help="no per-kernel breakdown (e.g. on a tree from before the kernel split)")
    args = ap.parse_args(argv)
    paper = str(ROOT / "configs" / "paper.yaml")
    rows: dict[str, tuple[dict, dict]] = {
        "import csc_env": cold_then_warm(IMPORT),
        "first reset (process)": cold_then_warm(RESET.format(paper=paper)),
        "first paper mission (process)": cold_then_warm(MISSION.format(paper=paper)),
    }
    if not args.skip_optimize:
        with tempfile.TemporaryDirectory(prefix="csc-opt-") as out:
            cmd = [sys.executable, "-c", "from csc_env.cli.main import main; raise SystemExit(main())",
                   "optimize", "--config",
                   str(ROOT / "configs" / "tiny_nsga2.yaml"), "--workers", "2",
                   "--no-progress", "--out"]
            with tempfile.TemporaryDirectory(prefix="csc-numba-") as cache:
                rows["csc optimize tiny, 2 workers"] = (run(cmd + [out + "/cold"], cache),
                                                         run(cmd + [out + "/warm"], cache))
            import csc_env.core

            if hasattr(csc_env.core, "warmup"):
                # what the optimiser does once it calls warmup() before starting its pool
                tiny = str(ROOT / "configs" / "tiny_nsga2.yaml")
                cmd[2] = ("from csc_env.config import load_config\n"
                          "from csc_env.core import warmup\n"
                          f"warmup(load_config({tiny!r}))\n" + cmd[2])
                with tempfile.TemporaryDirectory(prefix="csc-numba-") as cache:
                    rows["  the same, warmup() before the pool"] = (
                        run(cmd + [out + "/cold-w"], cache), run(cmd + [out + "/warm-w"], cache))
    kernels = {}
    if not args.skip_kernels:
        with tempfile.TemporaryDirectory(prefix="csc-numba-") as cache:
            kernels = run(KERNELS.format(paper=paper), cache)["inner"]

    print(f"{'':34s} {'cold wall':>9s} {'cold cpu':>9s} {'warm wall':>9s} {'warm cpu':>9s}"
          "  notice (cold, warm)")
    for name, (cold, warm) in rows.items():
        print(f"{name:34s} {cold['wall_s']:9.2f} {cold['cpu_s']:9.2f} {warm['wall_s']:9.2f} "
              f"{warm['cpu_s']:9.2f}  {cold['compile_notice']}, {warm['compile_notice']}")
    m_cold, m_warm = (r["inner"] for r in rows["first paper mission (process)"])
    print(f"{'  the mission alone (in process)':34s} {m_cold['mission_s']:9.2f} {'':9s} "
          f"{m_warm['mission_s']:9.2f}")
    if kernels:
        print("\nfirst call of each kernel on a cold cache (s, wall / cpu), in this order:")
    for name, (wall, cpu) in kernels.items():
        print(f"  {name:34s} {wall:7.2f} {cpu:7.2f}")
    load = os.getloadavg()[0]
    print(f"\nload average (1 min) at the end: {load:.2f} on {os.cpu_count()} cores")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "kernels": kernels,
                                               "load1": load}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
