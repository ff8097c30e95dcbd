"""Whole missions per second at the Table 4 point with the paper's gradient controller.

Target (issue 3): at most 25 ms per segregated paper mission (54 UAVs, 200 x 200 cells,
120 steps) on one core, so NSGA-II's 1 500 missions fit in under a minute on 2 cores.

Runs on one core (numba and BLAS threads pinned to 1 before import), after a warm-up mission
that compiles (or loads) the kernels. Reports, for segregated and not: ms per mission flown
alone (batch 1) and in batches, missions per second, and the split between the controller
(``policy.act``: the Voronoi moments) and the core's ``step`` (move, sense, fuse).

Usage::

    python benchmarks/bench_missions.py                # paper.yaml, 5 repeats
    python benchmarks/bench_missions.py --repeats 3 --batch 8 --out docs/results/bench
"""

from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def fly(cfg, policy, segregated, seeds):
    """One batch of missions; returns (total s, policy s, step s, f2 list)."""
    from csc_env.core import Simulation

    t0 = time.perf_counter()
    sim = Simulation(cfg, batch=len(seeds), segregated=segregated, record=True)
    sim.reset(world_seeds=seeds, sensor_seeds=seeds)
    policy.reset(sim, seed=0)
    t_pol = t_step = 0.0
    while not sim.done:
        a = time.perf_counter()
        u = policy.act(sim)
        b = time.perf_counter()
        sim.step(u)
        c = time.perf_counter()
        t_pol += b - a
        t_step += c - b
    f2 = [sim.metrics(i).f2 for i in range(sim.batch)]
    return time.perf_counter() - t0, t_pol, t_step, f2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--policy", default="gradient")
    ap.add_argument("--repeats", type=int, default=5, help="missions flown alone per setting")
    ap.add_argument("--batch", type=int, default=10, help="copies per batched run")
    ap.add_argument("--out", default=None, help="write bench.json and bench.md here")
    args = ap.parse_args(argv)

    from csc_baselines import make_policy
    from csc_env.config import load_config
    from csc_env.runs.files import write_json, write_text

    cfg = load_config(args.config)
    pol = make_policy(args.policy, cfg)
    fly(cfg, pol, True, [0])  # warm-up: compile / load the numba kernels
    fly(cfg, pol, False, [0])
    rows = []
    for seg in (True, False):
        alone = [fly(cfg, pol, seg, [s]) for s in range(args.repeats)]
        tot = np.array([a[0] for a in alone])
        pol_t = np.array([a[1] for a in alone])
        step_t = np.array([a[2] for a in alone])
        # batched: the fastest of 3 runs (other jobs on the machine only ever add time)
        bt, bp, bs, _ = min((fly(cfg, pol, seg, list(range(100, 100 + args.batch)))
                             for _ in range(3)), key=lambda r: r[0])
        row = {"load_avg_1min": os.getloadavg()[0],
            "segregated": seg, "n_agents": int(cfg.n_agents), "n_steps": cfg.mission.n_steps,
            "alone_ms_median": 1e3 * float(np.median(tot)), "alone_ms_min": 1e3 * float(tot.min()),
            "alone_policy_ms": 1e3 * float(np.median(pol_t)),
            "alone_step_ms": 1e3 * float(np.median(step_t)),
            "batch": args.batch, "batched_ms_per_mission": 1e3 * bt / args.batch,
            "batched_policy_ms": 1e3 * bp / args.batch, "batched_step_ms": 1e3 * bs / args.batch,
            "missions_per_s_alone": float(1.0 / np.median(tot)),
            "missions_per_s_batched": float(args.batch / bt),
        }
        rows.append(row)
    lines = [f"Whole missions, {args.config}, policy {args.policy}, one core "
             f"(NUMBA_NUM_THREADS=1), {cfg.n_agents} UAVs, {cfg.mission.n_steps} steps",
             "", "| segregation | ms/mission alone (median, min) | controller ms | step ms "
             f"| ms/mission in batch of {args.batch} | missions/s alone | missions/s batched |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {'yes' if r['segregated'] else 'no'} | {r['alone_ms_median']:.1f} "
                     f"({r['alone_ms_min']:.1f}) | {r['alone_policy_ms']:.1f} "
                     f"| {r['alone_step_ms']:.1f} | {r['batched_ms_per_mission']:.1f} "
                     f"| {r['missions_per_s_alone']:.1f} | {r['missions_per_s_batched']:.1f} |")
    seg = rows[0]
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        load = float("nan")
    lines += ["", f"Load average (1 min) at the end: {load:.2f} on {os.cpu_count()} cores "
                  "(other jobs slow every number here)."]
    lines += ["", f"Target: <= 25 ms per segregated mission; measured "
                  f"{min(seg['alone_ms_median'], seg['batched_ms_per_mission']):.1f} ms "
                  f"({'met' if min(seg['alone_ms_median'], seg['batched_ms_per_mission']) <= 25 else 'NOT met'})."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        out = Path(args.out)
        write_json(out / "bench.json", {"config": args.config, "policy": args.policy,
                                        "rows": rows, "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                            time.gmtime())})
        write_text(out / "bench.md", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
