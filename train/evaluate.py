"""Every policy on the same held-out worlds: the table of ``csc evaluate``.

Each policy flies world seeds ``first_world_seed .. first_world_seed + worlds - 1`` (explicit
seeds below ``2**31``, so never flown in training, whose worlds come from
:func:`csc_env.core.episode_seeds`) through :func:`csc_env.mission.run_missions`, with sensor
seed ``cfg.sensor_seed + w`` for world ``w`` and policy seed 0: a mission's numbers do not depend
on which command flew it. Written to the output folder (atomic writes):

* ``per_world.csv``: one row per policy and world (f2, detections, g1, g2, ...);
* ``summary.csv`` / ``summary.md`` / ``summary.json``: mean and sd per policy;
* ``evaluate.png``: mean f2 and detections with their sd and the per-world points.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from csc_env.config import CSCConfig
from csc_env.core.simulation import STREAM_SEED_FLOOR
from csc_env.io import write_json, write_text

__all__ = ["METRICS", "evaluate_policies", "write_results"]

#: Per-mission quantities in the table: (attribute of MissionMetrics, column label).
METRICS = (
    ("f2", "f2"),
    ("detected_sighting", "detections (sighting)"),
    ("detected_belief", "detections (belief)"),
    ("false_belief", "false (belief)"),
    ("g1", "g1"),
    ("g2", "g2"),
)


def evaluate_policies(cfg: CSCConfig, specs: Sequence[str], worlds: int = 30,
                      first_world_seed: int = 0, progress: bool = True) -> dict:
    """Fly every policy on the same worlds.

    Args:
        cfg: env config (e.g. ``configs/small.yaml`` or ``configs/paper.yaml``).
        specs: policy names for :func:`baselines.make_policy` (``ppo:PATH``, ``gradient``, ...).
        worlds: number of world seeds.
        first_world_seed: the first world seed.
        progress: progress bar over the policies.

    Returns:
        ``{"rows": per-world dicts, "summary": per-policy dicts, "world_seeds": [...]}``.

    Raises:
        ValueError: no policy, ``worlds < 1``, or world seeds reaching ``2**31`` (training worlds).
    """
    from baselines import make_policy
    from csc_env.mission import run_missions

    specs = [s.strip() for s in specs if s.strip()]
    if not specs:
        raise ValueError("--policies: give at least one policy, e.g. ppo:runs/x/best.zip,gradient")
    if worlds < 1:
        raise ValueError(f"--worlds must be >= 1, got {worlds}")
    if first_world_seed < 0 or first_world_seed + worlds > STREAM_SEED_FLOOR:
        raise ValueError(f"world seeds {first_world_seed}..{first_world_seed + worlds - 1} must lie "
                         "in [0, 2**31): seeds from 2**31 up are training worlds")
    seeds = list(range(first_world_seed, first_world_seed + worlds))
    policies = [(s, make_policy(s, cfg)) for s in specs]  # fail on a bad name before flying
    it = policies
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(policies, desc="evaluate", unit="policy")
    rows, summary = [], []
    for spec, pol in it:
        t0 = time.perf_counter()
        res = run_missions(cfg, pol, world_seeds=seeds, policy_seed=0, record_paths=False)
        wall = time.perf_counter() - t0
        for w, m in zip(seeds, res.metrics):
            row = {"policy": spec, "world_seed": w}
            row.update({k: getattr(m, k) for k, _ in METRICS})
            row["feasible"] = bool(m.feasible)
            rows.append(row)
        s = {"policy": spec, "worlds": len(seeds)}
        for k, _ in METRICS:
            v = np.array([getattr(m, k) for m in res.metrics], dtype=float)
            s[f"{k}_mean"] = float(v.mean())
            s[f"{k}_sd"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        s["feasible_fraction"] = float(np.mean([m.feasible for m in res.metrics]))
        s["wall_time_s"] = round(wall, 3)
        summary.append(s)
    return {"rows": rows, "summary": summary, "world_seeds": seeds}


def _csv(rows: list) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def markdown_table(summary: list) -> str:
    """Mean +- sd per policy as a Markdown table."""
    head = ["policy"] + [lab for _, lab in METRICS] + ["feasible"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        cells = [f"`{s['policy']}`"]
        for k, _ in METRICS:
            digits = 3 if k in ("f2", "g1", "g2") else 1
            cells.append(f"{s[k + '_mean']:.{digits}f} ± {s[k + '_sd']:.{digits}f}")
        cells.append(f"{100 * s['feasible_fraction']:.0f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _short(spec: str) -> str:
    """``ppo:runs/x/best.zip`` -> ``ppo:x/best`` for axis labels."""
    name, _, arg = spec.partition(":")
    if not arg:
        return spec
    p = Path(arg)
    return f"{name}:{p.parent.name + '/' if p.parent.name else ''}{p.stem}"


def _plot(result: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summ = result["summary"]
    names = [s["policy"] for s in summ]
    fig, axes = plt.subplots(1, 2, figsize=(4 + 1.6 * len(names), 4.2))
    for ax, (key, label) in zip(axes, (("f2", "f2 (fraction of uncertainty removed)"),
                                       ("detected_sighting", "targets detected (sighting)"))):
        mean = [s[f"{key}_mean"] for s in summ]
        sd = [s[f"{key}_sd"] for s in summ]
        x = np.arange(len(names))
        ax.bar(x, mean, yerr=sd, capsize=4, color="tab:blue", alpha=0.6)
        for i, n in enumerate(names):
            v = [r[key] for r in result["rows"] if r["policy"] == n]
            ax.plot(np.full(len(v), i) + np.linspace(-0.2, 0.2, len(v)), v, ".", color="k", ms=3)
            ax.annotate(f"{mean[i]:.3g}", (i, mean[i] + sd[i]), ha="center", va="bottom",
                        fontsize=8, xytext=(0, 3), textcoords="offset points")
        ax.set_xticks(x, [_short(n) for n in names], rotation=20, ha="right", fontsize=8)
        ax.margins(y=0.12)
        ax.set_ylabel(label)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def write_results(result: dict, out: "str | Path", title: str = "") -> Path:
    """Write the per-world CSV, the summary (CSV, Markdown, JSON) and the plot into ``out``."""
    out = Path(out)
    write_text(out / "per_world.csv", _csv(result["rows"]))
    write_text(out / "summary.csv", _csv(result["summary"]))
    seeds = result["world_seeds"]
    md = (f"{title}\n\nWorld seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} worlds), mean ± sd.\n\n"
          if title else "") + markdown_table(result["summary"])
    write_text(out / "summary.md", md)
    write_json(out / "summary.json", {"title": title, "world_seeds": seeds,
                                      "summary": result["summary"]})
    _plot(result, out / "evaluate.png", title)
    return out
