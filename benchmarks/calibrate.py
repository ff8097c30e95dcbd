"""Calibrate what the paper leaves out (docs/model.md §9) against its two headline numbers.

The paper gives f2 = 53.89 % with segregation and 12.99 % without at the Table 4 point, but not
the altitude ``h`` (footprint ``R_s = h tan 0.4``), the uncertainty gain ``k_phi``, the step
``dt``, the prior's shape (``p_floor``, ``p_peak``, bump ``sigma``, number of bumps) or the
boundary mode. This script flies the Table 4 point with the gradient controller and consensus
fusion over several worlds per setting and reports, per setting, mean and sd of f2 segregated
and not, their distance to the paper's pair and the ratio; per parameter, the sensitivity
(central-difference slope of f2 at the default); and a grid over ``h x k_phi``, with the
collapse onto ``L = k_phi (h / 100 m)^2 / dt`` that docs/model.md §9 mentions.

Calibration worlds are seeds ``1000 ..`` (``--first-world``), disjoint from the evaluation worlds
0..29 of ``csc compare``, so the compare table is not fitted to its own worlds.

Writes ``calibration.csv`` (one row per setting), ``calibration.md`` and ``calibration.png``.

Usage::

    python benchmarks/calibrate.py --out docs/results/calibration          # 12 worlds/setting
    python benchmarks/calibrate.py --quick --out /tmp/cal                   # 3 worlds, fewer values
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import numpy as np

PAPER = {"seg": 53.89, "noseg": 12.99}

#: One-at-a-time sweeps around the config's defaults: name -> (override key(s), values).
SWEEPS = {
    "altitude_m": (("uav.altitude_m",), [500.0, 600.0, 650.0, 700.0, 750.0, 800.0, 900.0]),
    "k_phi": (("uncertainty.k_phi",), [0.5, 0.625, 0.75, 0.875, 1.0, 1.25]),
    "dt_s": (("mission.dt_s",), [0.5, 1.0, 2.0]),
    "p_floor": (("prior.p_floor",), [0.2, 0.25, 0.3, 0.35, 0.4]),
    "p_peak": (("prior.p_peak",), [0.7, 0.75, 0.8, 0.85, 0.9]),
    "sigma_m": (("prior.sigma_min_m", "prior.sigma_max_m"),
                [(1000.0, 2000.0), (1500.0, 2500.0), (2000.0, 3000.0), (2500.0, 3500.0),
                 (3000.0, 4000.0)]),
    "n_bumps": (("prior.n_bumps",), [3, 5, 8]),
    "boundary": (("uav.boundary",), ["reflect", "none"]),
}
QUICK = {"altitude_m": [600.0, 700.0, 800.0], "k_phi": [0.5, 0.75, 1.0], "dt_s": [1.0, 2.0],
         "p_floor": [0.3], "p_peak": [0.8], "sigma_m": [(2000.0, 3000.0)], "n_bumps": [5],
         "boundary": ["reflect", "none"]}
GRID_H = [500.0, 600.0, 700.0, 800.0, 900.0]
GRID_K = [0.5, 0.75, 1.0, 1.25]


def _value_label(v) -> str:
    if isinstance(v, tuple):
        return "-".join(f"{x:g}" for x in v)
    return f"{v:g}" if isinstance(v, float) else str(v)


def _overrides(keys, value) -> dict:
    vals = value if isinstance(value, tuple) else (value,)
    return dict(zip(keys, vals))


def evaluate(cfg, seeds, batch: int):
    """Mean/sd of f2 (%) segregated and not over ``seeds`` with the gradient controller."""
    from csc_baselines import make_policy
    from csc_env.experiment.missions import run_missions

    out = {}
    for seg in (True, False):
        f2 = []
        for i in range(0, len(seeds), batch):
            res = run_missions(cfg, make_policy("gradient", cfg), segregated=seg,
                               world_seeds=seeds[i:i + batch], policy_seed=0, record_paths=False)
            f2 += [100 * m.f2 for m in res.metrics]
        key = "seg" if seg else "noseg"
        out[f"{key}_mean"] = float(np.mean(f2))
        out[f"{key}_sd"] = float(np.std(f2, ddof=1)) if len(f2) > 1 else 0.0
        out[f"{key}_min"], out[f"{key}_max"] = float(np.min(f2)), float(np.max(f2))
    out["distance"] = math.hypot(out["seg_mean"] - PAPER["seg"], out["noseg_mean"] - PAPER["noseg"])
    out["ratio"] = out["seg_mean"] / out["noseg_mean"] if out["noseg_mean"] > 0 else float("inf")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Calibrate h, k_phi, dt, prior shape, boundary.")
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--worlds", type=int, default=12, help="worlds per setting (default 12)")
    ap.add_argument("--first-world", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=6, help="worlds per batch of the core")
    ap.add_argument("--quick", action="store_true", help="3 worlds, few values, small grid")
    ap.add_argument("--no-grid", action="store_true", help="skip the h x k_phi grid")
    ap.add_argument("--out", default="results/calibration")
    args = ap.parse_args(argv)

    from tqdm.auto import tqdm

    from csc_env.config import load_config
    from csc_env.runs.files import atomic_write, write_text

    base = load_config(args.config)
    worlds = 3 if args.quick and args.worlds == 12 else args.worlds
    seeds = list(range(args.first_world, args.first_world + worlds))
    defaults = {
        "altitude_m": base.uav.altitude_m, "k_phi": base.uncertainty.k_phi,
        "dt_s": base.mission.dt_s, "p_floor": base.prior.p_floor, "p_peak": base.prior.p_peak,
        "sigma_m": (base.prior.sigma_min_m, base.prior.sigma_max_m),
        "n_bumps": base.prior.n_bumps, "boundary": base.uav.boundary,
    }
    # the settings: one-at-a-time sweeps, then the h x k_phi grid; duplicates flown once
    settings = []  # (sweep name, label, overrides)
    for name, (keys, values) in SWEEPS.items():
        for v in (QUICK[name] if args.quick else values):
            settings.append((name, _value_label(v), _overrides(keys, v), v))
    if not args.no_grid:
        gh = [600.0, 700.0, 800.0] if args.quick else GRID_H
        gk = [0.5, 0.75, 1.0] if args.quick else GRID_K
        for h in gh:
            for k in gk:
                settings.append(("grid", f"h={h:g},k_phi={k:g}",
                                 {"uav.altitude_m": h, "uncertainty.k_phi": k}, (h, k)))
    cache: dict = {}
    rows = []
    t0 = time.perf_counter()
    for name, label, ov, v in tqdm(settings, desc="calibrate", unit="setting"):
        key = tuple(sorted(ov.items()))
        if key not in cache:
            cfg = base.replace(**ov) if ov else base
            cache[key] = evaluate(cfg, seeds, args.batch)
        cfg_level = base.replace(**ov)
        level = (cfg_level.uncertainty.k_phi * (cfg_level.uav.altitude_m / 100.0) ** 2
                 / cfg_level.mission.dt_s)
        rows.append({"sweep": name, "value": label, "level_L": level,
                     "is_default": (name != "grid" and v == defaults[name]) or
                                   (name == "grid" and v == (defaults["altitude_m"], defaults["k_phi"])),
                     **{k: ov[k] for k in ov}, **cache[key]})
    wall = time.perf_counter() - t0
    out = Path(args.out)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_write(out / "calibration.csv", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in fields})

    # sensitivity: central difference around the default of each numeric sweep
    sens = []
    for name, (keys, _) in SWEEPS.items():
        rs = [r for r in rows if r["sweep"] == name]
        d = defaults[name]
        if isinstance(d, str) or len(rs) < 2:
            if len(rs) >= 2:
                sens.append((name, "categorical",
                             " / ".join(f"{r['value']}: {r['seg_mean']:.1f}, {r['noseg_mean']:.1f}"
                                        for r in rs), ""))
            continue
        xs = np.array([np.mean(r_v) if isinstance(r_v, tuple) else float(r_v) for r_v in
                       [(tuple(float(x) for x in r["value"].split("-")) if name == "sigma_m"
                         else float(r["value"])) for r in rs]])
        x0 = float(np.mean(d)) if isinstance(d, tuple) else float(d)
        below = [i for i in range(len(xs)) if xs[i] < x0]
        above = [i for i in range(len(xs)) if xs[i] > x0]
        if not below or not above:
            continue
        i, j = below[-1], above[0]
        ds = (rs[j]["seg_mean"] - rs[i]["seg_mean"]) / (xs[j] - xs[i])
        dn = (rs[j]["noseg_mean"] - rs[i]["noseg_mean"]) / (xs[j] - xs[i])
        # elasticity: points of f2 per 10 % change of the parameter
        sens.append((name, f"{ds:+.3g} / {dn:+.3g} points per unit",
                     f"{ds * 0.1 * x0:+.2f} / {dn * 0.1 * x0:+.2f}", f"{xs[i]:g}..{xs[j]:g}"))
    best = sorted(rows, key=lambda r: r["distance"])[:8]
    dflt = [r for r in rows if r["is_default"]][0]
    lines = [f"## Calibration of the unstated parameters ({args.config}, Table 4 point, gradient "
             f"controller, consensus fusion)", "",
             f"{worlds} worlds per setting (seeds {seeds[0]}..{seeds[-1]}, disjoint from the "
             f"evaluation worlds 0..29); f2 in % as mean ± sd; paper: {PAPER['seg']} % segregated, "
             f"{PAPER['noseg']} % not. Distance = sqrt((seg - 53.89)^2 + (no-seg - 12.99)^2) in "
             f"points. {len(cache)} distinct settings, {wall:.0f} s.", "",
             f"**Defaults of {args.config}**: seg {dflt['seg_mean']:.1f} ± {dflt['seg_sd']:.1f}, "
             f"no-seg {dflt['noseg_mean']:.1f} ± {dflt['noseg_sd']:.1f}, distance "
             f"{dflt['distance']:.1f}, ratio {dflt['ratio']:.2f}.", ""]
    for name in SWEEPS:
        rs = [r for r in rows if r["sweep"] == name]
        if len(rs) < 2:
            continue
        lines += [f"### {name}", "", "| value | L = k_phi (h/100)^2 / dt | f2 seg (%) | f2 no-seg (%) "
                  "| ratio | distance |", "|---|---:|---|---|---:|---:|"]
        for r in rs:
            star = " (default)" if r["is_default"] else ""
            lines.append(f"| {r['value']}{star} | {r['level_L']:.2f} | {r['seg_mean']:.1f} ± "
                         f"{r['seg_sd']:.1f} | {r['noseg_mean']:.1f} ± {r['noseg_sd']:.1f} "
                         f"| {r['ratio']:.2f} | {r['distance']:.1f} |")
        lines.append("")
    grid = [r for r in rows if r["sweep"] == "grid"]
    if grid:
        hs = sorted({r["uav.altitude_m"] for r in grid})
        ks = sorted({r["uncertainty.k_phi"] for r in grid})
        lines += ["### h x k_phi grid: f2 seg / no-seg (%), distance", "",
                  "| h (m) \\ k_phi | " + " | ".join(f"{k:g}" for k in ks) + " |",
                  "|---|" + "---|" * len(ks)]
        for h in hs:
            cells = []
            for k in ks:
                r = [g for g in grid if g["uav.altitude_m"] == h and g["uncertainty.k_phi"] == k][0]
                cells.append(f"{r['seg_mean']:.1f} / {r['noseg_mean']:.1f} ({r['distance']:.1f})")
            lines.append(f"| {h:g} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["### Sensitivity at the default (seg / no-seg)", "",
              "| parameter | slope | f2 change for +10 % of the parameter (points) | between |",
              "|---|---|---|---|"]
    for s in sens:
        lines.append("| " + " | ".join(s) + " |")
    lines += ["", "### Closest settings to the paper", "",
              "| sweep | value | f2 seg (%) | f2 no-seg (%) | ratio | distance |",
              "|---|---|---|---|---:|---:|"]
    for r in best:
        lines.append(f"| {r['sweep']} | {r['value']} | {r['seg_mean']:.1f} ± {r['seg_sd']:.1f} "
                     f"| {r['noseg_mean']:.1f} ± {r['noseg_sd']:.1f} | {r['ratio']:.2f} "
                     f"| {r['distance']:.1f} |")
    md = "\n".join(lines) + "\n"
    write_text(out / "calibration.md", md)
    _plot(rows, defaults, out / "calibration.png", worlds)
    print(md)
    print(f"wrote {out / 'calibration.csv'}, {out / 'calibration.md'}, {out / 'calibration.png'}")
    return 0


def _plot(rows, defaults, path, worlds):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from csc_env.experiment.plots import save_figure

    names = [n for n in SWEEPS if len([r for r in rows if r["sweep"] == n]) >= 2]
    n_panels = len(names) + 1
    ncol = 3
    nrow = int(math.ceil(n_panels / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.3 * ncol, 3.3 * nrow), squeeze=False)
    for ax, name in zip(axes.flat, names):
        rs = [r for r in rows if r["sweep"] == name]
        x = np.arange(len(rs))
        for key, c, lab in (("seg", "#1f77b4", "segregated"), ("noseg", "#ff7f0e", "not segregated")):
            ax.errorbar(x, [r[f"{key}_mean"] for r in rs], yerr=[r[f"{key}_sd"] for r in rs],
                        color=c, marker="o", capsize=3, label=lab)
            ax.axhline(PAPER[key], color=c, ls=":", lw=1.2)
        for i, r in enumerate(rs):
            if r["is_default"]:
                ax.axvline(i, color="grey", lw=0.8, ls="--")
        ax.set_xticks(x)
        ax.set_xticklabels([r["value"] for r in rs], fontsize=7, rotation=30)
        ax.set_title(name, fontsize=10)
        ax.set_ylabel("f2 (%)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc="upper left")
    ax = axes.flat[len(names)]
    for key, c, m in (("seg", "#1f77b4", "o"), ("noseg", "#ff7f0e", "s")):
        pts = [r for r in rows if r["sweep"] in ("grid", "altitude_m", "k_phi", "dt_s")]
        ax.scatter([r["level_L"] for r in pts], [r[f"{key}_mean"] for r in pts], color=c,
                   marker=m, s=18, label=key)
        ax.axhline(PAPER[key], color=c, ls=":", lw=1.2)
    ax.set_xlabel("L = k_phi (h / 100 m)^2 / dt")
    ax.set_ylabel("f2 (%)")
    ax.set_title("collapse onto L (h, k_phi, dt sweeps)", fontsize=10)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    for extra in list(axes.flat)[len(names) + 1:]:
        extra.axis("off")
    fig.suptitle(f"Calibration at the Table 4 point: mean ± sd over {worlds} worlds; dotted: "
                 f"paper (53.89 %, 12.99 %); dashed: default", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
