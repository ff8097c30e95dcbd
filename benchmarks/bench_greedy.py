"""Milliseconds per paper mission with the team planner and the greedy planner, against the
gradient controller.

Targets: a segregated paper mission (54 UAVs, 200 x 200 cells, 120 steps) within 1 s on one
core for greedy (issue 12), within 10 s for the team planner (issue 17, its paper.yaml
settings). Runs on one core (numba and BLAS threads pinned to 1 before import; pin the process
too, ``taskset -c 1``), after a warm-up mission that compiles (or loads) the kernels; reports
the median over ``--repeats`` missions flown alone (worlds 1000, 1001, ...), the split between
the planner (``policy.act``) and the core's ``step``, the CPU time (what time-sharing on a
crowded core does not stretch), the gradient controller's time in the same run (the ratios are
what survive a loaded machine) and the load average before and after.

Usage::

    taskset -c 1 python benchmarks/bench_greedy.py           # paper.yaml, planner, greedy, gradient
    python benchmarks/bench_greedy.py --policies greedy --horizon 4 --n-turns 7 --no-segregation
    python benchmarks/bench_greedy.py --config configs/small.yaml
"""

from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def fly(cfg, policy, segregated, seed):
    """One mission flown alone (``bench_missions.fly`` on one world); (total s, policy s,
    step s, CPU s, f2). The CPU time of this (single-threaded) process is what a shared core
    does not stretch by time-sharing."""
    from bench_missions import fly as fly_batch

    cpu = time.process_time()
    total, t_pol, t_step, f2 = fly_batch(cfg, policy, segregated, [seed])
    return total, t_pol, t_step, time.process_time() - cpu, f2[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--horizon", type=int, default=6, help="look-ahead steps (policy default 6)")
    ap.add_argument("--n-turns", type=int, default=5, help="turn rates tried (policy default 5)")
    ap.add_argument("--paths", default="constant", help="constant | turn-straight")
    ap.add_argument("--repeats", type=int, default=5, help="missions flown per policy")
    ap.add_argument("--no-segregation", action="store_true")
    ap.add_argument("--policies", default="planner,greedy,gradient",
                    help="comma-separated; greedy takes --horizon/--n-turns/--paths, the others "
                         "the config's settings (e.g. planner: cfg.controller.planner_*)")
    args = ap.parse_args(argv)

    from csc_baselines import make_policy
    from csc_baselines.greedy import GreedyPolicy
    from csc_env.config import load_config

    cfg = load_config(args.config)
    seg = not args.no_segregation
    names = [n.strip() for n in args.policies.split(",") if n.strip()]
    if "gradient" not in names:
        names.append("gradient")  # the reference of the ratios
    policies = {n: GreedyPolicy(args.horizon, args.n_turns, paths=args.paths) if n == "greedy"
                else make_policy(n, cfg) for n in names}
    print(f"{args.config}, segregated={seg}, greedy horizon={args.horizon} "
          f"n_turns={args.n_turns} paths={args.paths}, one core, median of {args.repeats} missions")
    if "planner" in policies:
        c = cfg.controller
        print(f"planner: horizon={c.planner_horizon} sweep_every={c.planner_sweep_every} "
              f"blocks={list(c.planner_blocks)} n_turns={c.planner_turns}")
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    rows = {}
    for name, pol in policies.items():
        fly(cfg, pol, seg, 10_000)  # warm-up: compile or load the kernels
        runs = np.array([fly(cfg, pol, seg, 1000 + r)[:4] for r in range(args.repeats)])
        tot, act, step, cpu = np.median(runs, axis=0) * 1e3
        rows[name] = tot, cpu
        print(f"{name:9s} {tot:8.1f} ms/mission  (act {act:7.1f} ms, step {step:6.1f} ms; "
              f"CPU {cpu:8.1f} ms)")
    for name in rows:
        if name != "gradient":
            print(f"{name} / gradient: {rows[name][0] / rows['gradient'][0]:.1f}x wall, "
                  f"{rows[name][1] / rows['gradient'][1]:.1f}x CPU")
    if "planner" in rows and "greedy" in rows:
        print(f"planner / greedy: {rows['planner'][0] / rows['greedy'][0]:.1f}x wall, "
              f"{rows['planner'][1] / rows['greedy'][1]:.1f}x CPU")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
