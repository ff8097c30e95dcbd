"""Re-evaluate the fronts of finished ``csc optimize`` runs on other worlds.

A run re-evaluates its front once, on ``optimizer.reeval_seeds`` worlds from ``world_seed +
reeval_offset`` (``summary.json``'s ``hypervolume.reeval``). Whether a comparison of fronts holds
on worlds the runs never met, or on more of them, is a question of those worlds: this flies every
design of each run's ``pareto.csv`` again, with the run's own config and inner controller, on
``--worlds`` worlds from ``--first-world``, judges feasibility as the run did
(``optimizer.constraint``) and gives the hypervolume of the feasible re-evaluated points from the
run's reference point (as in ``summary.json``):

    python benchmarks/reeval_fronts.py --first-world 5000 --worlds 100 --workers 2 \\
        --out docs/results/robust/reeval100_s7 RUNS/one-world-s7 RUNS/adaptive-s7 RUNS/fixed-10-s7

Writes ``OUT.json`` (per run: the new and the run's own hypervolume, and per design its means
on both world sets) and ``OUT.md`` (the table, with each run's difference to the first run on
both sets).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from csc_env.config import load_config
from csc_env.optimize.executors import make_executor
from csc_env.optimize.problem import VARIABLE_NAMES, SegregationProblem
from csc_env.optimize.run import hypervolume, hypervolume_reference
from csc_env.runs.files import atomic_write


def reevaluate(run_dir: "str | Path", world_seeds, *, executor: str = "serial", workers: int = 1) -> dict:
    """Fly the front of the finished run in ``run_dir`` on ``world_seeds``.

    Returns ``{"run", "worlds", "hv", "hv_run", "points", "missions", "wall_s"}``: ``hv`` the
    hypervolume of the designs feasible on these worlds at their mean ``f2``, ``hv_run`` the
    run's own (``summary.json``), ``points`` one dict per design of ``pareto.csv``.
    """
    run = Path(run_dir)
    cfg = load_config(run / "config.yaml")
    summary = json.loads((run / "summary.json").read_text())
    with open(run / "pareto.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    xs = [[float(r[c]) for c in VARIABLE_NAMES] for r in rows]
    problem = SegregationProblem(cfg)  # judges the constraints as the run did
    seeds = [int(s) for s in world_seeds]
    t0 = time.perf_counter()
    ex = make_executor(executor, cfg, cfg.optimizer.policy, workers=workers)
    try:
        results = ex.evaluate(xs, seeds) if xs else []
    finally:
        ex.close()
    points = []
    for r, x, res in zip(rows, xs, results):
        points.append({"f1": res["f1"], "x": x,
                       "f2": res["f2"], "f2_sd": res["f2_sd"], "g1": res["g1"], "g2": res["g2"],
                       "feasible": bool(problem.summary_of_result(res)["feasible"]),
                       "run_f2": float(r["reeval_f2_mean"]),
                       "run_feasible": r["reeval_feasible"] == "True"})
    ref = hypervolume_reference(cfg)
    ok = [p for p in points if p["feasible"]]
    return {"run": str(run), "worlds": f"{len(seeds)} worlds from {seeds[0]}" if seeds else "none",
            "hv": hypervolume([p["f1"] for p in ok], [p["f2"] for p in ok], ref),
            "hv_run": float(summary["hypervolume"]["reeval"]),
            "feasible_points": len(ok), "points": points, "missions": len(xs) * len(seeds),
            "wall_s": time.perf_counter() - t0}


def table(results: list[dict], first_world: int, worlds: int) -> str:
    base = results[0]
    lines = [f"| run | HV on {worlds} worlds from {first_world} | - first run | HV of the run's own "
             "re-evaluation | - first run | front (feasible here) |", "|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {Path(r['run']).name} | {r['hv']:.3f} | {r['hv'] - base['hv']:+.3f} | "
                     f"{r['hv_run']:.3f} | {r['hv_run'] - base['hv_run']:+.3f} | "
                     f"{len(r['points'])} ({r['feasible_points']}) |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="finished csc optimize run folders")
    ap.add_argument("--first-world", type=int, required=True, help="first world seed")
    ap.add_argument("--worlds", type=int, default=100, help="worlds to fly each design on (100)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", required=True, help="OUT.json and OUT.md are written")
    args = ap.parse_args(argv)
    if args.worlds < 1:
        ap.error("--worlds: at least 1")
    for run in args.runs:
        for name in ("config.yaml", "summary.json", "pareto.csv"):
            if not (Path(run) / name).is_file():
                ap.error(f"{run}: no {name} (not a finished csc optimize run)")
    seeds = range(args.first_world, args.first_world + args.worlds)
    results = []
    for run in args.runs:
        r = reevaluate(run, seeds, executor="process" if args.workers > 1 else "serial",
                       workers=args.workers)
        print(f"{Path(run).name}: HV {r['hv']:.3f} on these worlds, {r['hv_run']:.3f} on the run's "
              f"own ({r['missions']} missions, {r['wall_s']:.0f} s)", file=sys.stderr)
        results.append(r)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/reeval_fronts.py " + " ".join(sys.argv[1:] if argv is None else argv)
    with atomic_write(out.with_suffix(".json")) as f:
        json.dump({"command": cmd, "first_world": args.first_world, "worlds": args.worlds,
                   "runs": results}, f, indent=1)
    with atomic_write(out.with_suffix(".md")) as f:
        f.write(table(results, args.first_world, args.worlds))
    print(table(results, args.first_world, args.worlds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
