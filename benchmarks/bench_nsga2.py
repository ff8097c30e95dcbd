"""Benchmark: NSGA-II mission segregation at the paper's budget (docs/model.md §8).

Population 50, 30 generations, one world seed per individual (configs/paper_nsga2.yaml), the
gradient controller, on a process pool (default 2 workers). Reports the wall time of the whole
search (pool start-up included), missions per second, the re-evaluation time, and whether the
final front reaches or dominates the paper's Table 4 point evaluated in the same model.

    python benchmarks/bench_nsga2.py                       # the full paper budget, 2 workers
    python benchmarks/bench_nsga2.py --generations 3       # a quick look

Writes the run folder (``--out``, default a temporary folder) and ``bench_nsga2.json`` in it;
prints the numbers as JSON. Target: the full budget in under 60 s on a 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper_nsga2.yaml"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executor", default="process", choices=("process", "ray", "serial"))
    ap.add_argument("--generations", type=int)
    ap.add_argument("--population", type=int)
    ap.add_argument("--out", help="run folder (default: a new temporary folder)")
    ap.add_argument("--progress", action="store_true")
    args = ap.parse_args(argv)

    from csc_env.config import load_config
    from csc_env.runs.files import write_json
    from csc_env.optimize.run import optimize

    overrides = {}
    if args.generations:
        overrides["optimizer.generations"] = args.generations
    if args.population:
        overrides["optimizer.population"] = args.population
    cfg = load_config(args.config, overrides=overrides)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_nsga2_"))
    t0 = time.perf_counter()
    summary = optimize(cfg, out, executor=args.executor, workers=args.workers,
                       progress=args.progress, log=lambda s: print(s, file=sys.stderr))
    total = time.perf_counter() - t0
    ref = summary["reference"]
    front = json.loads((out / "pareto.json").read_text())["points"]
    result = {
        "config": str(args.config), "population": cfg.optimizer.population,
        "generations": cfg.optimizer.generations, "seeds_per_individual": cfg.optimizer.seeds_per_individual,
        "executor": args.executor, "workers": args.workers,
        "evaluations": summary["evaluations"], "missions": summary["missions"],
        "search_wall_s": round(summary["search_wall_s"], 2),
        "missions_per_s": round(summary["missions_per_s"], 2),
        "reeval_wall_s": round(summary["reeval_wall_s"], 2),
        "total_wall_s_incl_startup_and_reeval": round(total, 2),
        "target_search_under_60_s": summary["search_wall_s"] < 60.0,
        "front_size": len(front),
        "front": [(p["f1"], round(p["f2"], 4), round(p["reeval_f2_mean"], 4), round(p["reeval_f2_sd"], 4))
                  for p in front],
        "reference": {"label": ref["label"], "f1": ref["search"]["f1"],
                      "f2_search_seed": round(ref["search"]["f2"], 4),
                      "feasible_search_seed": ref["search"]["feasible"],
                      "f2_reeval_mean": round(ref["reeval"]["f2"], 4),
                      "f2_reeval_sd": round(ref["reeval"]["f2_sd"], 4),
                      "front_reaches": ref["front_reaches"], "front_dominates": ref["front_dominates"],
                      "dominated_by_front_points": ref["dominated_by"],
                      "dominated_on_reeval_by": ref["dominated_by_on_reeval"]},
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "out": str(out),
    }
    write_json(out / "bench_nsga2.json", result)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
