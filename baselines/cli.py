"""``csc simulate`` and ``csc compare``: the paper's mission and its segregation comparison.

``csc simulate`` flies one mission and writes ``metrics.json`` plus the figures of the paper's
Figs. 6 and 7; ``csc compare`` flies the Table 4 point over many world seeds, segregated and
not, for each fusion mode and scripted policy, and writes the table (CSV, Markdown, JSON) and a
plot beside the paper's 53.89 % and 12.99 %. Both drive :func:`csc_env.mission.run_missions`.

Seeds: world ``w`` is flown with sensor seed ``cfg.sensor_seed + w`` (the runner's default) and
policy seed ``--policy-seed`` (default 0), so a mission's numbers do not depend on which
command, batch or worker flew it.
"""

from __future__ import annotations

import csv
import platform
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

__all__ = ["register", "PAPER_F2", "simulate", "compare", "summarise", "mission_row"]

#: The paper's headline result at the Table 4 point (f2, fraction of uncertainty removed).
PAPER_F2 = {True: 0.5389, False: 0.1299}

#: Per-mission quantities summarised by ``csc compare`` (name, label, scale for display).
COMPARE_METRICS = (
    ("f2", "f2 (%)", 100.0),
    ("detected_sighting", "detected, sighting", 1.0),
    ("detected_belief", "detected, belief", 1.0),
    ("false_belief", "false, belief", 1.0),
    ("g1", "g1", 1.0),
    ("g2", "g2", 1.0),
)


# ----------------------------------------------------------------------------- helpers
def _parse_overrides(items: Optional[Sequence[str]]) -> dict:
    import yaml

    from csc_env.config import ConfigError

    out = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set expects KEY=VALUE (e.g. uav.altitude_m=800), got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: cannot parse value {value!r}: {exc}") from None
    return out


def _load(args, extra: Optional[dict] = None):
    from csc_env.config import load_config

    overrides = _parse_overrides(getattr(args, "set", None))
    overrides.update(extra or {})
    return load_config(args.config, overrides=overrides)


def _check_policy(spec: str, cfg):
    from csc_env.config import ConfigError

    from . import make_policy

    try:
        return make_policy(spec, cfg)
    except ValueError as exc:
        raise ConfigError(f"--policy: {exc}") from None


def mission_row(m) -> dict:
    """The scalar numbers of one :class:`~csc_env.core.MissionMetrics` as a flat dict."""
    return {
        "f1": int(m.f1), "f2": float(m.f2), "g1": float(m.g1), "g2": float(m.g2),
        "feasible": bool(m.feasible), "detected_sighting": int(m.detected_sighting),
        "detected_belief": int(m.detected_belief), "false_belief": int(m.false_belief),
        "n_targets": int(m.n_targets), "reflections": int(m.reflections),
        **{f"q_S{j + 1}": float(v) for j, v in enumerate(np.atleast_1d(m.q))},
        **{f"ratio_S{j + 1}": float(v) for j, v in enumerate(np.atleast_1d(m.ratio))},
    }


def _run_info(args) -> dict:
    import csc_env

    return {"argv": list(sys.argv), "csc_env_version": csc_env.__version__,
            "python": platform.python_version(),
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


# ----------------------------------------------------------------------------- simulate
def simulate(args) -> int:
    """``csc simulate``: one mission, metrics table, ``metrics.json`` and figures."""
    from csc_env.io import write_json
    from csc_env.mission import run_missions
    from csc_env.plots import write_mission_figures

    extra = {"fusion.mode": args.fusion} if args.fusion else {}
    cfg = _load(args, extra)
    policy = _check_policy(args.policy, cfg)
    segregated = False if args.no_segregation else cfg.mission.segregated
    world_seed = cfg.world_seed if args.world_seed is None else args.world_seed
    from csc_env.config import ConfigError

    if world_seed < 0:
        raise ConfigError(f"--world-seed must be >= 0, got {world_seed}")
    if args.policy_seed < 0:
        raise ConfigError(f"--policy-seed must be >= 0, got {args.policy_seed}")
    if args.gif_every < 1:
        raise ConfigError(f"--gif-every must be >= 1, got {args.gif_every}")
    frames: list = []

    def keep_frame(sim):
        if sim.k % args.gif_every == 0 or sim.k == sim.n_steps:
            frames.append((sim.k, sim.team_uncertainty()[0].astype(np.float32)))

    on_step = keep_frame if args.gif else None
    res = run_missions(cfg, policy, segregated=segregated, world_seeds=[world_seed],
                       policy_seed=args.policy_seed, record_paths=True, progress=not args.quiet,
                       on_step=on_step)
    if args.gif:
        res.extra["frames"] = [(0, res.sim.phi0[0].astype(np.float32))] + frames
    m = res.metrics[0]
    out = Path(args.out)
    doc = {
        "config": str(args.config), "overrides": _parse_overrides(args.set),
        "policy": args.policy, "segregated": bool(segregated), "fusion": cfg.fusion.mode,
        "world_seed": int(world_seed), "sensor_seed": int(res.sensor_seeds[0]),
        "policy_seed": int(args.policy_seed), "design": list(res.sim.layout.design.as_vector()),
        "n_agents": int(res.sim.n_agents), "n_steps": int(res.sim.n_steps),
        "wall_time_s": float(res.wall_time_s), "summary": mission_row(m),
        "metrics": m.as_dict(),
        "paper_f2": PAPER_F2[bool(segregated)] if is_table4_point(cfg) else None,
        "info": _run_info(args),
    }
    write_json(out / "metrics.json", doc)
    label = (f"{args.policy}, {'segregated' if segregated else 'not segregated'}, "
             f"fusion {cfg.fusion.mode}, {res.sim.n_agents} UAVs")
    files = [] if args.no_figures else write_mission_figures(res, out, title=label, gif=args.gif)
    _print_mission_table(doc, m, res, label, files, out, quiet=args.quiet)
    return 0


def _print_mission_table(doc, m, res, label, files, out, quiet=False):
    from rich.console import Console
    from rich.table import Table

    con = Console(width=None if sys.stdout.isatty() else 120)
    tab = Table(title=f"csc simulate: {label}, world {doc['world_seed']}")
    tab.add_column("metric")
    tab.add_column("value", justify="right")
    tab.add_column("note")
    seg = doc["segregated"]
    tab.add_row("f1 (agents)", str(m.f1), "")
    tab.add_row("f2 (uncertainty removed)", f"{100 * m.f2:.2f} %",
                f"paper {100 * PAPER_F2[seg]:.2f} % ({'seg.' if seg else 'no seg.'})"
                if doc["paper_f2"] is not None else "")
    for j, (q, r) in enumerate(zip(np.atleast_1d(m.q), np.atleast_1d(m.ratio))):
        name = f"S{j + 1}" if seg else "O"
        tab.add_row(f"  q_{name}", f"{100 * q:.2f} %", f"φ̄(t_f)/φ̄(0) = {r:.3f}")
    tab.add_row("g1 (<= 0)", f"{m.g1:+.3f}", "mean φ̄ ratio - 0.5")
    tab.add_row("g2 (<= 0)", f"{m.g2:+.3f}", "0.6 - sighted / N_T")
    tab.add_row("feasible", str(m.feasible), "")
    tab.add_row("detected (sighting)", f"{m.detected_sighting} / {m.n_targets}", "Z = 1 seen")
    tab.add_row("detected (belief)", f"{m.detected_belief} / {m.n_targets}",
                f"P >= p_detect at t_f; {m.false_belief} false")
    tab.add_row("wall reflections", str(m.reflections), "")
    tab.add_row("wall time", f"{1e3 * res.wall_time_s:.0f} ms", f"{res.sim.n_steps} steps")
    con.print(tab)
    if not quiet:
        con.print(f"wrote {out / 'metrics.json'}" + "".join(f"\n      {f}" for f in files))


# ----------------------------------------------------------------------------- compare
def _compare_task(task):
    """Worker: one (setting, chunk of world seeds) -> list of per-mission rows."""
    cfg_dict, policy, fusion, seg, seeds, policy_seed, batch = task
    from csc_env.config import load_config
    from csc_env.mission import run_missions

    from . import make_policy

    cfg = load_config(cfg_dict, overrides={"fusion.mode": fusion})
    rows = []
    for i in range(0, len(seeds), batch):
        chunk = seeds[i:i + batch]
        res = run_missions(cfg, make_policy(policy, cfg), segregated=seg, world_seeds=chunk,
                           policy_seed=policy_seed, record_paths=False)
        for w, s, m in zip(res.world_seeds, res.sensor_seeds, res.metrics):
            rows.append({"policy": policy, "fusion": fusion, "segregated": bool(seg),
                         "world_seed": int(w), "sensor_seed": int(s),
                         "wall_ms": 1e3 * res.wall_time_s / len(chunk), **mission_row(m)})
    return rows


def is_table4_point(cfg) -> bool:
    """The config flies the paper's Table 4 mission (200 x 200 cells, x of Table 4)?"""
    d = cfg.mission.design
    return (cfg.region.nx, cfg.region.ny) == (200, 200) and \
        (d.n_cx, d.n_cy, tuple(d.team_sizes)) == (160, 112, (16, 14, 15, 9)) and \
        abs(d.psi0_deg - 60.2014) < 1e-6 and abs(d.speed_m_s - 72.6563) < 1e-6


def summarise(rows: Sequence[dict], paper: bool = True) -> list:
    """Mean, sd (ddof 1), min and max of every :data:`COMPARE_METRICS` entry per setting.

    ``paper``: attach the paper's f2 to the gradient/consensus rows.
    """
    keys = list(dict.fromkeys((r["policy"], r["fusion"], r["segregated"]) for r in rows))
    out = []
    for pol, fu, seg in keys:
        sel = [r for r in rows if (r["policy"], r["fusion"], r["segregated"]) == (pol, fu, seg)]
        s = {"policy": pol, "fusion": fu, "segregated": seg, "n_worlds": len(sel),
             "n_agents": sel[0]["f1"], "n_targets_mean": float(np.mean([r["n_targets"] for r in sel])),
             "feasible_fraction": float(np.mean([r["feasible"] for r in sel])),
             "paper_f2": (PAPER_F2[bool(seg)] if paper and fu == "consensus"
                          and pol.startswith("gradient") else None)}
        for name, _, _ in COMPARE_METRICS:
            v = np.array([r[name] for r in sel], dtype=float)
            s[f"{name}_mean"] = float(v.mean())
            s[f"{name}_sd"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
            s[f"{name}_min"] = float(v.min())
            s[f"{name}_max"] = float(v.max())
        out.append(s)
    return out


def _ratios(rows: Sequence[dict]) -> list:
    """Per (policy, fusion): mean f2 with / without segregation, paired over the same worlds."""
    out = []
    for pol, fu in dict.fromkeys((r["policy"], r["fusion"]) for r in rows):
        seg = {r["world_seed"]: r["f2"] for r in rows
               if (r["policy"], r["fusion"], r["segregated"]) == (pol, fu, True)}
        non = {r["world_seed"]: r["f2"] for r in rows
               if (r["policy"], r["fusion"], r["segregated"]) == (pol, fu, False)}
        common = sorted(set(seg) & set(non))
        if not common:
            continue
        a = np.array([seg[w] for w in common])
        b = np.array([non[w] for w in common])
        d = a - b
        out.append({"policy": pol, "fusion": fu, "n_worlds": len(common),
                    "f2_seg_mean": float(a.mean()), "f2_noseg_mean": float(b.mean()),
                    "ratio_of_means": float(a.mean() / b.mean()) if b.mean() > 0 else float("inf"),
                    "diff_mean": float(d.mean()),
                    "diff_sd": float(d.std(ddof=1)) if len(d) > 1 else 0.0,
                    "seg_better_fraction": float(np.mean(d > 0))})
    return out


def _fmt(s: dict, name: str, scale: float, digits: int) -> str:
    m, sd = scale * s[f"{name}_mean"], scale * s[f"{name}_sd"]
    lo, hi = scale * s[f"{name}_min"], scale * s[f"{name}_max"]
    return f"{m:.{digits}f} ± {sd:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def compare_markdown(summary: Sequence[dict], ratios: Sequence[dict], header: str) -> str:
    """The Markdown table of ``csc compare`` (mean ± sd [min, max] per setting)."""
    lines = [header, "",
             "| policy | fusion | segregation | agents | f2 (%) | paper f2 (%) | detected, sighting "
             "| detected, belief | false, belief | g1 | g2 | feasible |",
             "|---|---|---|---:|---|---:|---|---|---|---|---|---:|"]
    for s in summary:
        paper = f"{100 * s['paper_f2']:.2f}" if s["paper_f2"] is not None else ""
        lines.append(
            f"| {s['policy']} | {s['fusion']} | {'yes (4 teams)' if s['segregated'] else 'no (1 team)'} "
            f"| {s['n_agents']} | {_fmt(s, 'f2', 100, 1)} | {paper} "
            f"| {_fmt(s, 'detected_sighting', 1, 1)} | {_fmt(s, 'detected_belief', 1, 1)} "
            f"| {_fmt(s, 'false_belief', 1, 1)} | {_fmt(s, 'g1', 1, 3)} | {_fmt(s, 'g2', 1, 3)} "
            f"| {100 * s['feasible_fraction']:.0f} % |")
    lines += ["", "Segregated vs. not, paired over the same worlds:", "",
              "| policy | fusion | f2 seg. (%) | f2 no seg. (%) | ratio | seg. - no seg. (points) "
              "| worlds where seg. wins |",
              "|---|---|---:|---:|---:|---|---:|"]
    for r in ratios:
        lines.append(f"| {r['policy']} | {r['fusion']} | {100 * r['f2_seg_mean']:.1f} "
                     f"| {100 * r['f2_noseg_mean']:.1f} | {r['ratio_of_means']:.2f} "
                     f"| {100 * r['diff_mean']:+.1f} ± {100 * r['diff_sd']:.1f} "
                     f"| {100 * r['seg_better_fraction']:.0f} % |")
    lines += ["", "Cells: mean ± sd [min, max] over the worlds. The paper (Table 4 point, "
              "gradient controller, consensus fusion): 53.89 % segregated, 12.99 % not."]
    return "\n".join(lines) + "\n"


def _write_csv(path: Path, rows: Sequence[dict]) -> None:
    from csc_env.io import atomic_write

    fields = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_write(path, newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})


def compare(args) -> int:
    """``csc compare``: the Table 4 point over many worlds, segregated vs. not."""
    from tqdm.auto import tqdm

    from csc_env.config import ConfigError, config_to_dict
    from csc_env.io import write_json, write_text
    from csc_env.plots import plot_compare

    cfg = _load(args)
    if args.worlds < 1:
        raise ConfigError(f"--worlds must be >= 1, got {args.worlds}")
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    if args.first_world < 0:
        raise ConfigError(f"--first-world must be >= 0, got {args.first_world}")
    if args.policy_seed < 0:
        raise ConfigError(f"--policy-seed must be >= 0, got {args.policy_seed}")
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    fusions = [f.strip() for f in args.fusion.split(",") if f.strip()]
    if not policies:
        raise ConfigError("--policies: give at least one policy")
    for f in fusions:
        if f not in ("consensus", "sum", "none"):
            raise ConfigError(f"--fusion: unknown fusion mode {f!r}; choose from consensus, sum, none")
    if not fusions:
        raise ConfigError("--fusion: give at least one fusion mode")
    for p in policies:
        _check_policy(p, cfg)
    seeds = list(range(args.first_world, args.first_world + args.worlds))
    cfg_dict = config_to_dict(cfg)
    settings = [(p, f, seg) for p in policies for f in fusions for seg in (True, False)]
    if args.batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {args.batch}")
    if args.workers == 1:  # batches in order: the bar moves once per batch
        chunks = [seeds[i:i + args.batch] for i in range(0, len(seeds), args.batch)]
    else:
        n_chunks = min(args.workers, len(seeds))
        chunks = [sorted(seeds[i::n_chunks]) for i in range(n_chunks)]
    tasks = [(cfg_dict, p, f, seg, c, args.policy_seed, args.batch) for (p, f, seg) in settings
             for c in chunks]
    t0 = time.perf_counter()
    rows: list = []
    bar = tqdm(total=len(settings) * len(seeds), desc="compare", unit="mission",
               disable=args.quiet)
    if args.workers == 1:
        for t in tasks:
            bar.set_postfix_str(f"{t[1]}/{t[2]}/{'seg' if t[3] else 'noseg'}")
            r = _compare_task(t)
            rows.extend(r)
            bar.update(len(r))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=args.workers,
                                 mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(_compare_task, t) for t in tasks]
            for fut in as_completed(futs):
                r = fut.result()
                rows.extend(r)
                bar.update(len(r))
    bar.close()
    wall = time.perf_counter() - t0
    order = {s: i for i, s in enumerate(settings)}
    rows.sort(key=lambda r: (order[(r["policy"], r["fusion"], r["segregated"])], r["world_seed"]))
    summary = summarise(rows, paper=is_table4_point(cfg))
    ratios = _ratios(rows)
    out = Path(args.out)
    d = cfg.mission.design
    header = (f"## csc compare: {args.config}, design x = ({d.n_cx}, {d.n_cy}, "
              f"{', '.join(map(str, d.team_sizes))}, {d.psi0_deg:g}, {d.speed_m_s:g}), "
              f"world seeds {seeds[0]}..{seeds[-1]}")
    md = compare_markdown(summary, ratios, header)
    _write_csv(out / "per_world.csv", rows)
    _write_csv(out / "compare.csv", summary)
    _write_csv(out / "ratios.csv", ratios)
    write_text(out / "compare.md", md)
    write_json(out / "compare.json", {
        "config": str(args.config), "overrides": _parse_overrides(args.set), "worlds": seeds,
        "policies": policies, "fusion": fusions, "policy_seed": args.policy_seed,
        "paper_f2": {"segregated": PAPER_F2[True], "not_segregated": PAPER_F2[False]},
        "summary": summary, "ratios": ratios, "wall_time_s": wall, "workers": args.workers,
        "info": _run_info(args)})
    files = [out / n for n in ("per_world.csv", "compare.csv", "ratios.csv", "compare.md",
                               "compare.json")]
    if not args.no_figures:
        files.append(plot_compare(summary, out / "compare.png",
                                  paper=PAPER_F2 if is_table4_point(cfg) else None,
                                  title=f"{args.config}: {len(seeds)} worlds per bar "
                                        f"(mean, sd, min-max); ★ paper"))
    _print_compare(summary, ratios, wall, files, quiet=args.quiet)
    return 0


def _print_compare(summary, ratios, wall, files, quiet=False):
    from rich.console import Console
    from rich.table import Table

    con = Console(width=None if sys.stdout.isatty() else 150)
    tab = Table(title="csc compare: f2 = uncertainty removed (mean ± sd [min, max])")
    for c in ("policy", "fusion", "seg.", "f2 (%)", "paper", "sighted", "belief", "g1", "g2"):
        tab.add_column(c)
    for s in summary:
        tab.add_row(s["policy"], s["fusion"], "yes" if s["segregated"] else "no",
                    _fmt(s, "f2", 100, 1),
                    f"{100 * s['paper_f2']:.2f}" if s["paper_f2"] is not None else "",
                    f"{s['detected_sighting_mean']:.1f}", f"{s['detected_belief_mean']:.1f}",
                    f"{s['g1_mean']:+.3f}", f"{s['g2_mean']:+.3f}")
    con.print(tab)
    for r in ratios:
        con.print(f"{r['policy']:>10s} / {r['fusion']:<9s}: seg {100 * r['f2_seg_mean']:.1f} % vs "
                  f"no-seg {100 * r['f2_noseg_mean']:.1f} %, ratio {r['ratio_of_means']:.2f}, "
                  f"seg wins in {100 * r['seg_better_fraction']:.0f} % of worlds")
    if not quiet:
        con.print(f"{wall:.1f} s; wrote " + ", ".join(str(f) for f in files))


# ----------------------------------------------------------------------------- register
def register(sub) -> None:
    """Add ``simulate`` and ``compare`` to the ``csc`` sub-command parser."""
    from . import POLICY_NAMES

    s = sub.add_parser("simulate", help="fly one mission; metrics table, metrics.json, figures",
                       description="Fly one mission and write metrics.json and the figures of the "
                                   "paper's Figs. 6 and 7 (and an animation with --gif).")
    s.add_argument("--config", default="configs/paper.yaml", help="YAML config (default: %(default)s)")
    s.add_argument("--policy", default="gradient",
                   help=f"controller: {', '.join(POLICY_NAMES)} (default: %(default)s)")
    s.add_argument("--no-segregation", action="store_true",
                   help="one team over the whole region (the paper's comparison)")
    s.add_argument("--fusion", choices=("consensus", "sum", "none"), default=None,
                   help="override fusion.mode")
    s.add_argument("--world-seed", type=int, default=None, help="world seed (default: config's)")
    s.add_argument("--policy-seed", type=int, default=0, help="seed of the policy (default 0)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="config override, dotted path (repeatable), e.g. uav.altitude_m=800")
    s.add_argument("--out", default="results/simulate", help="output directory (default: %(default)s)")
    s.add_argument("--gif", action="store_true", help="also write mission.gif")
    s.add_argument("--gif-every", type=int, default=2, help="steps between GIF frames (default 2)")
    s.add_argument("--no-figures", action="store_true", help="write metrics.json only")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=simulate)

    c = sub.add_parser("compare", help="segregated vs. not over many worlds (the paper's claim)",
                       description="Fly the config's design point over world seeds "
                                   "FIRST..FIRST+W-1, segregated and not, for each fusion mode and "
                                   "policy; write compare.csv/.md/.json, per_world.csv, compare.png.")
    c.add_argument("--config", default="configs/paper.yaml", help="YAML config (default: %(default)s)")
    c.add_argument("--worlds", type=int, default=30, help="number of world seeds (default 30)")
    c.add_argument("--first-world", type=int, default=0, help="first world seed (default 0)")
    c.add_argument("--policies", default="gradient,lawnmower,random",
                   help="comma-separated policies (default: %(default)s)")
    c.add_argument("--fusion", default="consensus,sum",
                   help="comma-separated fusion modes (default: %(default)s)")
    c.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    c.add_argument("--batch", type=int, default=10,
                   help="worlds per batch of the core (memory; default 10)")
    c.add_argument("--policy-seed", type=int, default=0, help="seed of the policies (default 0)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="config override, dotted path (repeatable)")
    c.add_argument("--out", default="results/compare", help="output directory (default: %(default)s)")
    c.add_argument("--no-figures", action="store_true", help="tables only")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=compare)
