"""Seconds per paper mission flown by the shipped learned policy, against the gradient controller.

Target (issue 12): a learned paper mission (54 UAVs, 200 x 200 cells, 120 steps) within 0.5 s on
one core. Torch, numba and BLAS are pinned to one thread before import; after a warm-up mission
(kernels compiled or loaded, torch initialised) each policy flies ``--repeats`` missions alone
through the mission runner (observations built, network evaluated, core stepped); the median is
reported with the load average (the machine is shared: the ratio to the gradient controller in
the same run is what survives the load).

Usage::

    python benchmarks/bench_learned.py                    # configs/paper.yaml, learned vs gradient
    python benchmarks/bench_learned.py --policy ppo:runs/x/final.zip --no-segregation
"""

from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def fly(cfg, policy, segregated: bool, seed: int) -> tuple[float, float]:
    """One mission through the mission runner; returns (seconds, f2)."""
    from csc_env.experiment.missions import run_missions

    t0 = time.perf_counter()
    res = run_missions(cfg, policy, world_seeds=[seed], segregated=segregated, record_paths=False)
    return time.perf_counter() - t0, res.metrics[0].f2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--policy", default="learned", help="policy spec (default: learned)")
    ap.add_argument("--repeats", type=int, default=5, help="missions flown per policy")
    ap.add_argument("--no-segregation", action="store_true")
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from csc_env.config import load_config
    from csc_env.policy import make_policy

    cfg = load_config(args.config)
    seg = not args.no_segregation
    load0 = os.getloadavg()[0]
    print(f"{args.config} ({cfg.n_agents} UAVs, {cfg.mission.n_steps} steps), segregated={seg}, "
          f"one thread, median of {args.repeats} missions; load average {load0:.2f} at start")
    rows = {}
    for spec in (args.policy, "gradient"):
        pol = make_policy(spec, cfg)
        fly(cfg, pol, seg, 10_000)  # warm-up
        runs = np.array([fly(cfg, pol, seg, 1000 + r) for r in range(args.repeats)])
        rows[spec] = float(np.median(runs[:, 0]))
        print(f"{spec:24s} {rows[spec]:7.3f} s/mission  (min {runs[:, 0].min():.3f}, "
              f"f2 mean {runs[:, 1].mean():.3f})")
    ratio = rows[args.policy] / rows["gradient"]
    print(f"{args.policy} / gradient: {ratio:.1f}x; load average {os.getloadavg()[0]:.2f} at end "
          f"(target: {args.policy} <= 0.5 s on an idle core)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
