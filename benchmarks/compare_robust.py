"""Robust segregation: one world per design (the paper), fixed 10 worlds, and adaptive replication,
back to back on this machine, each front re-evaluated on the same fresh worlds.

Three ``csc optimize`` runs at the paper's population and generations (50 x 30), in one process
one after the other, on the same executor and worker count:

* ``one-world``: ``configs/paper_nsga2.yaml`` (``seeds_per_individual: 1``);
* ``adaptive``: ``configs/robust_nsga2.yaml`` (adaptive replication, see docs/optimize.md);
* ``fixed-10``: ``configs/paper_nsga2.yaml`` with ``seeds_per_individual: 10``.

All three re-evaluate their fronts on ``--reeval`` worlds (default 30) from world
``--reeval-offset`` (default 1000), so the fresh worlds are the same for all and disjoint from
every search world. For each run: the hypervolume of the re-evaluated front (pymoo ``HV`` of
``(f1, -f2)`` from the fixed reference point ``(4 * bounds.team_size[1] + 1, 0) = (81, 0)``,
points feasible on the re-evaluation means), the search missions, the search wall time and the
whole run's wall time, and ``uptime`` before and after. Writes ``OUT.json``, ``OUT.md`` (the
table) and ``OUT.png`` (the three re-evaluated fronts with error bars: mean +- standard error over
the re-evaluation worlds, sd / sqrt(30)), and keeps the run folders under ``--runs-dir`` (default ``OUT_runs/``).

    python benchmarks/compare_robust.py --out docs/results/robust/compare --workers 2
    python benchmarks/compare_robust.py --out /tmp/c --generations 3      # a quick look
    python benchmarks/compare_robust.py --out docs/results/robust/seeds --workers 1 --seeds 2,3

With ``--seeds``, each of the three runs is repeated for every NSGA-II seed (``optimizer.seed``;
labels ``one-world-s2`` ...) and the table ends with the mean and sd over the seeds of each
run's re-evaluated hypervolume, with the number of seeds on which it beats the one-world run,
and the paired comparison of each two runs (mean ± standard error of the per-seed difference,
seeds ahead), also with each seed's fronts counted from their common start, the most of the
three runs' fewest feasible agents (:func:`paired_summary`);
``OUT_hv.png`` plots each run's hypervolume against the seed. The seeds then share the search
worlds (``world_seed + 0 ..``): with ``--world-stride S`` seed ``s`` searches on its own,
``world_seed = S * s``, so that the replicates also sample the luck of the search worlds (the
re-evaluation worlds stay the same, ``world_seed + reeval_offset`` of the config, an offset that
is negative from seed 11 on with a stride of 100):

    python benchmarks/compare_robust.py --out docs/results/robust/seeds_fresh --workers 1 --seeds 4,5,6 --world-stride 100
    python benchmarks/compare_robust.py --out /tmp/cc --seeds 1,2,3 --only one-world --only adaptive \
        --set optimizer.constraint_correction=true
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = (
    ("one-world", "paper_nsga2.yaml", {}),
    ("adaptive", "robust_nsga2.yaml", {}),
    ("fixed-10", "paper_nsga2.yaml", {"optimizer.seeds_per_individual": 10}),
)


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output path without suffix")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executor", default="process", choices=("process", "ray", "serial"))
    ap.add_argument("--reeval", type=int, default=30)
    ap.add_argument("--reeval-offset", type=int, default=1000)
    ap.add_argument("--generations", type=int)
    ap.add_argument("--only", action="append", help="run only these labels (repeatable)")
    ap.add_argument("--seeds", help="comma-separated NSGA-II seeds (optimizer.seed); default the config's")
    ap.add_argument("--world-stride", type=int, default=0,
                    help="with --seeds: seed s also searches on its own worlds, from world_seed = "
                         "STRIDE * s (the re-evaluation worlds stay the same for every seed); 0 "
                         "(default): every seed searches on the config's worlds")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override for every run flown (repeatable), e.g. "
                         "optimizer.constraint_correction=true with --only adaptive")
    ap.add_argument("--runs-dir", help="where the three run folders go (default OUT_runs)")
    ap.add_argument("--resume", action="store_true",
                    help="continue a run whose folder holds an unfinished run's checkpoint (its wall "
                         "times are then marked resumed: not comparable)")
    ap.add_argument("--from-json", action="append", metavar="FILE:LABEL[=NEW]",
                    help="fly nothing: take run LABEL from an earlier OUT.json (as NEW), repeatable; "
                         "writes the table and the plot of the runs taken")
    args = ap.parse_args(argv)
    if args.from_json:
        return _combine(args)

    from csc_env.cli.args import parse_overrides
    from csc_env.config import load_config
    from csc_env.optimize.run import optimize
    from csc_env.runs.files import write_json
    from csc_env.runs.folders import read_status

    out = Path(args.out)
    runs_dir = Path(args.runs_dir) if args.runs_dir else out.parent / f"{out.name}_runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    record = {"command": " ".join([Path(sys.executable).name, *sys.argv]),
              "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "platform": platform.platform()},
              "executor": args.executor, "workers": args.workers,
              "reeval_worlds": f"{args.reeval} worlds from world_seed + {args.reeval_offset}",
              "runs": {}}
    extra_overrides = parse_overrides(args.set)  # --set, for every run
    seeds = [int(v) for v in args.seeds.split(",")] if args.seeds else [None]
    if args.world_stride and (seeds == [None] or args.world_stride < 0):
        ap.error("--world-stride: needs --seeds and a stride > 0")
    todo = [(label if seed is None else f"{label}-s{seed}", config,
             {**extra, **({} if seed is None else {"optimizer.seed": seed})}, seed)
            for seed in seeds for label, config, extra in RUNS if not args.only or label in args.only]
    for label, config, extra, seed in todo:
        overrides = {"optimizer.reeval_seeds": args.reeval, "optimizer.reeval_offset": args.reeval_offset,
                     **extra}
        overrides.update(extra_overrides)
        if args.world_stride:
            base_world = int(load_config(ROOT / "configs" / config).world_seed)
            first = args.world_stride * seed  # this seed's search worlds, and the re-evaluation
            # worlds of every other run (world_seed + reeval_offset fixed; the config refuses an
            # offset that would reach into the search worlds)
            overrides.update({"world_seed": first,
                              "optimizer.reeval_offset": base_world + args.reeval_offset - first})
        if args.generations:
            overrides["optimizer.generations"] = args.generations
        cfg = load_config(ROOT / "configs" / config, overrides=overrides)
        folder = runs_dir / label
        before = uptime()
        t0 = time.perf_counter()
        resumed = bool(args.resume and (folder / "checkpoint.json").exists()
                       and (read_status(folder) or {}).get("state") != "finished")
        log = lambda m, label=label: print(f"[{label}] {m}", file=sys.stderr)  # noqa: E731
        if resumed:
            s = optimize(None, folder, executor=args.executor, workers=args.workers, progress=False,
                         resume=True, log=log)
        else:
            s = optimize(cfg, folder, executor=args.executor, workers=args.workers, progress=False,
                         reuse=True, log=log)
        wall = time.perf_counter() - t0
        pts = json.loads((folder / "pareto.json").read_text())["points"]
        record["runs"][label] = {
            "config": f"configs/{config}", "overrides": overrides, "world_seed": int(cfg.world_seed), "folder": str(folder),
            "hv_reeval": s["hypervolume"]["reeval"], "hv_search": s["hypervolume"]["search"],
            "hv_reference_point": s["hypervolume"]["reference_point"],
            "missions": s["missions"], "evaluations": s["evaluations"],
            "search_wall_s": s["search_wall_s"], "reeval_wall_s": s["reeval_wall_s"],
            "run_wall_s": wall, "front_size": s["front_size"],
            "reeval_feasible_points": s["hypervolume"]["reeval_points"],
            "replication": s["replication"], "uptime_before": before, "uptime_after": uptime(),
            **({"resumed": "wall times cover the resumed part only: not comparable"} if resumed else {}),
            "front": [{k: p.get(k) for k in ("f1", "f2", "reeval_f2_mean", "reeval_f2_sd", "reeval_feasible",
                                             "worlds")} for p in pts],
        }
        print(f"{label:10s} HV re-evaluated {s['hypervolume']['reeval']:.3f}, {s['missions']} missions, "
              f"search {s['search_wall_s']:.1f} s, run {wall:.1f} s", file=sys.stderr)
        write_json(out.with_suffix(".json"), record)  # after every run: a kill keeps what is done

    _write_table_and_plot(record, out, args)
    return 0


def _combine(args) -> int:
    from csc_env.runs.files import write_json

    out = Path(args.out)
    record = {"combined_from": args.from_json, "runs": {}}
    for spec in args.from_json:
        file, _, labels = spec.rpartition(":")
        old, _, new = labels.partition("=")
        src = json.loads(Path(file).read_text())
        record.setdefault("machine", src.get("machine"))
        record.setdefault("reeval_worlds", src.get("reeval_worlds"))
        record["runs"][new or old] = {**src["runs"][old], "from": f"{file}:{old}",
                                      "command": src.get("command")}
    write_json(out.with_suffix(".json"), record)
    _write_table_and_plot(record, out, args)
    return 0


def _write_table_and_plot(record: dict, out: Path, args) -> None:
    from csc_env.runs.files import write_text

    runs = record["runs"]
    base = runs.get("one-world")
    lines = ["| run | HV re-evaluated | HV search | front (feasible re-evaluated) | missions | "
             "search wall s (x one-world) | run wall s (x one-world) | load before -> after |",
             "|---|---|---|---|---|---|---|---|"]

    def x(r, key):
        return f" ({r[key] / base[key]:.2f}x)" if base else ""

    for label, r in runs.items():
        load = (r["uptime_before"].split("load average:")[-1].split(",")[0].strip() + " -> "
                + r["uptime_after"].split("load average:")[-1].split(",")[0].strip())
        name = f"{label} (resumed)" if r.get("resumed") else label
        lines.append(f"| {name} | {r['hv_reeval']:.3f} | {r['hv_search']:.3f} | {r['front_size']} "
                     f"({r['reeval_feasible_points']}) | {r['missions']} | {r['search_wall_s']:.1f}"
                     f"{x(r, 'search_wall_s')} | {r['run_wall_s']:.1f}{x(r, 'run_wall_s')} | {load} |")
    lines += _seed_summary(runs)
    lines += paired_summary(runs)
    write_text(out.with_suffix(".md"), "\n".join(lines) + "\n")
    _plot(runs, out.with_suffix(".png"), args)
    _plot_hv_by_seed(runs, out.with_name(out.name + "_hv.png"))
    print("\n".join(lines))


def _by_seed(runs: dict) -> dict:
    """``{RUN: {SEED: record}}`` of the runs labelled ``RUN-sSEED`` (the others left out), in the
    order of ``runs``."""
    by = {}
    for label, r in runs.items():
        base, sep, seed = label.rpartition("-s")
        if sep and seed.isdigit():
            by.setdefault(base, {})[int(seed)] = r
    return by


def _seed_summary(runs: dict) -> list:
    """Lines of the per-run mean and sd over NSGA-II seeds (labels ``RUN-sSEED``), with the number of
    seeds on which the run's re-evaluated hypervolume beats the one-world run's and is at least
    the fixed-10 run's, and the mean missions; [] for one seed."""
    records = _by_seed(runs)
    by = {b: {k: r["hv_reeval"] for k, r in rs.items()} for b, rs in records.items()}
    missions = {b: [r["missions"] for r in rs.values()] for b, rs in records.items()}
    if not by or max(len(v) for v in by.values()) < 2:
        return []
    one, ten = by.get("one-world", {}), by.get("fixed-10", {})

    def count(hv, other, better):
        if not other:
            return "-"
        shared = [k for k in hv if k in other]
        return f"{sum(better(hv[k], other[k]) for k in shared)} of {len(shared)}"

    lines = ["", "| run | seeds | HV re-evaluated, mean ± sd over seeds | seeds beating one-world | "
                 "seeds at least fixed-10 | missions, mean |", "|---|---|---|---|---|---|"]
    for base, hv in by.items():
        v = np.array(list(hv.values()))
        sd = f" ± {v.std(ddof=1):.3f}" if len(v) > 1 else ""
        wins = "-" if base == "one-world" else count(hv, one, lambda a, b: a > b)
        atleast = "-" if base == "fixed-10" else count(hv, ten, lambda a, b: a >= b)
        lines.append(f"| {base} | {', '.join(map(str, hv))} | {v.mean():.3f}{sd} | {wins} | {atleast} | "
                     f"{np.mean(missions[base]):.0f} |")
    return lines


PAIRS = (("adaptive", "fixed-10"), ("adaptive", "one-world"), ("fixed-10", "one-world"))


def common_start_hv(run: dict, start: float) -> float:
    """The hypervolume of ``run``'s re-evaluated feasible front counted from ``start`` agents
    on: every point's ``f1`` raised to at least ``start`` (the strip below ``start`` left out,
    each point still covering what it covers above it); the run's own ``hv_reeval`` when
    ``start`` is its fewest feasible agents."""
    from csc_env.optimize.run import hypervolume

    pts = [p for p in run["front"] if p["reeval_feasible"]]
    ref = run["hv_reference_point"]  # as summary.json gives it: {"f1": 81.0, "f2": 0.0}
    ref = (ref["f1"], ref["f2"])
    return hypervolume([max(p["f1"], start) for p in pts], [p["reeval_f2_mean"] for p in pts], ref)


def paired_summary(runs: dict) -> list:
    """Lines of the paired comparison over NSGA-II seeds (labels ``RUN-sSEED``): for each pair of
    :data:`PAIRS`, over the seeds both ran, the mean ± standard error of the per-seed difference
    of re-evaluated hypervolume and the seeds ahead; then the same with each seed's three fronts
    counted from their common start (the most of the runs' fewest feasible agents,
    :func:`common_start_hv`), which leaves out the low-agent strip that one run's front reaches
    and another's does not. [] for fewer than two seeds."""
    by = {}
    for base, rs in _by_seed(runs).items():
        for seed, r in rs.items():
            by.setdefault(seed, {})[base] = r
    names = {n for pair in PAIRS for n in pair}
    start = {}
    for seed, rs in by.items():
        firsts = [min(p["f1"] for p in r["front"] if p["reeval_feasible"])
                  for b, r in rs.items() if b in names and any(p["reeval_feasible"] for p in r["front"])]
        start[seed] = max(firsts) if firsts else 0.0
    lines = []
    for a, b in PAIRS:
        seeds = sorted(k for k, rs in by.items() if a in rs and b in rs)
        if len(seeds) < 2:
            continue
        d = np.array([by[k][a]["hv_reeval"] - by[k][b]["hv_reeval"] for k in seeds])
        c = np.array([common_start_hv(by[k][a], start[k]) - common_start_hv(by[k][b], start[k])
                      for k in seeds])
        row = [f"{a} - {b}", str(len(seeds))]
        for x in (d, c):
            row += [f"{x.mean():+.3f} ± {x.std(ddof=1) / np.sqrt(len(x)):.3f}",
                    f"{int((x > 0).sum())} of {len(x)}"]
        lines.append("| " + " | ".join(row) + " |")
    if not lines:
        return []
    return ["", "| paired, per seed | seeds | HV re-evaluated: mean ± SE of the difference | ahead | "
                "HV from the common start: mean ± SE | ahead |", "|---|---|---|---|---|---|", *lines]


def _plot_hv_by_seed(runs: dict, path: Path) -> None:
    """Runs of several seeds (``RUN-sSEED``): each run's re-evaluated hypervolume against the seed,
    one line per run; nothing for fewer than two seeds."""
    by = {b: {k: r["hv_reeval"] for k, r in rs.items()} for b, rs in _by_seed(runs).items()}
    seeds = sorted({k for v in by.values() for k in v})
    if len(seeds) < 2:
        return
    from csc_env.experiment.plots import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    for base, hv in by.items():
        ks = sorted(hv)
        ax.plot(ks, [hv[k] for k in ks], marker="o", lw=1,
                label=f"{base}: {np.mean(list(hv.values())):.2f} mean")
    ax.set_xticks(seeds)
    ax.set_xlabel("NSGA-II seed (optimizer.seed)")
    ax.set_ylabel("hypervolume of the re-evaluated front")
    ax.set_title("Re-evaluated hypervolume per seed (same fresh worlds)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)


#: runs beyond which the fronts' plot gives one legend entry a run kind, not one a run
MAX_LEGEND_RUNS = 12


def _plot(runs: dict, path: Path, args) -> None:
    """The re-evaluated fronts with standard-error bars; runs of several seeds (``RUN-sSEED``):
    one colour per run, one marker per seed."""
    from csc_env.experiment.plots import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    shifts = np.linspace(-0.25, 0.25, max(len(runs), 2))
    bases = list(dict.fromkeys(label.rpartition("-s")[0] or label for label in runs))
    seeds = list(dict.fromkeys(label.rpartition("-s")[2] for label in runs if label.rpartition("-s")[0]))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "os^Dv"
    kinds = {}  # many runs: one legend entry a run kind, on its first run (its seeds, mean HV)
    if len(runs) > MAX_LEGEND_RUNS:
        by, seen = _by_seed(runs), set()
        for label in runs:
            base = label.rpartition("-s")[0]
            if base in by and base not in seen:
                seen.add(base)
                hv = [r["hv_reeval"] for r in by[base].values()]
                kinds[label] = f"{base}: {len(hv)} seeds, HV {np.mean(hv):.2f} mean"
    for (label, r), shift in zip(runs.items(), shifts):
        base, _, seed = label.rpartition("-s")
        base = base or label
        pts = [p for p in r["front"] if p["reeval_feasible"]]
        f1 = np.array([p["f1"] for p in pts], float)
        m = np.array([p["reeval_f2_mean"] for p in pts])
        sd = np.array([p["reeval_f2_sd"] for p in pts])
        se = sd / np.sqrt(args.reeval)  # the precision of each mean, not the world-to-world scatter
        marker = markers[seeds.index(seed) % len(markers)] if seed in seeds and base != label else "o"
        if len(runs) <= MAX_LEGEND_RUNS:
            name = (f"{label}: HV {r['hv_reeval']:.2f}, {r['missions']} missions, "
                    f"{r['run_wall_s']:.0f} s")
        else:
            name = kinds.get(label)
        ax.errorbar(f1 + shift, 100 * m, yerr=100 * se, fmt=marker, ms=3.5, capsize=2, lw=0.8,
                    color=colours[bases.index(base) % len(colours)], label=name)
    ax.set_xlabel("f1: number of UAVs")
    ax.set_ylabel(f"f2 re-evaluated (%): mean ± se, {args.reeval} worlds")
    ax.set_title("NSGA-II fronts (pop 50, 30 gens) re-evaluated on the same fresh worlds", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7 if len(runs) > 5 else 8, loc="lower right")
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
