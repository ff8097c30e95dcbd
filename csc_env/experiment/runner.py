"""The one experiment runner: policies x designs x worlds -> rows -> summaries -> files.

Every command that flies many missions and tabulates them goes through here: ``csc compare``
(the paper's main experiment: the Table 4 point segregated vs. not, per fusion mode and policy),
``csc evaluate`` (every policy on the same held-out worlds), ``csc report`` and the NSGA-II
objective and re-evaluation (:func:`csc_env.optimize.problem.evaluate_design` summarises
:func:`fly` rows).

* A :class:`Setting` is one (policy spec, fusion mode, segregation, design vector); ``None``
  fields mean "the config's".
* :func:`run_experiment` flies every setting on every world seed, as batches of the core, in the
  project's one process pool (:class:`csc_env.runs.pool.TaskPool`), and returns one
  row per mission (:func:`mission_row` plus the setting and seeds), in setting then world order.
* :func:`summarise` gives mean / sd (ddof 1) / min / max of :data:`METRICS` per setting;
  :func:`paired_ratios` the segregated-vs-not comparison over the same worlds.
* :func:`write_csv`, :func:`markdown_table`, :func:`write_json` (atomic) and
  :func:`csc_env.experiment.plots.plot_summary` write them, the same way for every command.

Seed convention (``docs/mission.md``): a mission's numbers depend only on (config, design,
policy, world seed, sensor seed, policy seed). World ``w`` is flown with sensor seed
``cfg.sensor_seed + w`` and policy seed ``policy_seed`` (default 0), whatever batch, worker or
command flies it.
"""

from __future__ import annotations

import csv
import io
import platform
import sys
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, NamedTuple, Optional, Sequence

import numpy as np
from pydantic import ValidationError
from tqdm.auto import tqdm

import csc_env
from csc_env.config import ConfigError, CSCConfig, DesignConfig, format_validation_error
from csc_env.config.paper import PAPER_F2
from csc_env.core.layout import design_from_vector
from csc_env.core.simulation import STREAM_SEED_FLOOR
from csc_env.experiment.missions import run_missions
from csc_env.experiment.plots import plot_summary
from csc_env.policy import make_policy
from csc_env.runs.files import write_json, write_text
from csc_env.runs.pool import TaskPool
from csc_env.runs.procs import cap_workers

__all__ = ["METRICS", "Setting", "mission_row", "fly", "run_experiment", "summarise",
           "paired_ratios", "csv_text", "write_csv", "markdown_table", "format_stat",
           "DEFAULT_POLICY_SEED", "setting_config", "Prepared", "prepare_settings", "evaluate_policies", "check_held_out",
           "write_evaluation", "EVALUATE_TABLE", "run_info"]

#: Policy seed used when none is given (one value for every command and API).
DEFAULT_POLICY_SEED = 0


@dataclass(frozen=True)
class Metric:
    """A per-mission quantity in the tables: attribute, label, display scale and digits."""

    name: str
    label: str
    percent: bool = False  # shown times 100 (f2 as %)
    digits: int = 3


#: Per-mission quantities summarised by every experiment table.
METRICS = (
    Metric("f2", "f2 (%)", percent=True, digits=1),
    Metric("detected_sighting", "detected, sighting", digits=1),
    Metric("detected_belief", "detected, belief", digits=1),
    Metric("false_belief", "false, belief", digits=1),
    Metric("g1", "g1", digits=3),
    Metric("g2", "g2", digits=3),
)


@dataclass(frozen=True)
class Setting:
    """One column of an experiment: what is flown (``None``: the config's value)."""

    policy: str
    fusion: Optional[str] = None
    segregated: Optional[bool] = None
    design: Optional[tuple] = None  # 8-vector (n_cX, n_cY, N_S1..4, psi0_deg, v_m_s)

    def resolve(self, cfg: CSCConfig) -> "Setting":
        d = self.design if self.design is not None else tuple(cfg.mission.design.as_vector())
        return Setting(self.policy, self.fusion or cfg.fusion.mode,
                       cfg.mission.segregated if self.segregated is None else bool(self.segregated),
                       tuple(float(v) for v in d))

    def key(self) -> tuple:
        return (self.policy, self.fusion, self.segregated, self.design)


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


def _design_text(design: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.10g}" for v in design) + ")"


def fly(cfg: CSCConfig, policy, world_seeds: Sequence[int], *, design=None,
        segregated: Optional[bool] = None, policy_seed: int = DEFAULT_POLICY_SEED,
        batch: int = 0, label: Optional[str] = None) -> list[dict]:
    """Fly ``policy`` (a :class:`~csc_env.policy.Policy`) on every world; one row per mission.

    Args:
        design: a :class:`~csc_env.config.DesignConfig` (default the config's).
        batch: worlds per batch of the core (0: all in one batch; never changes the numbers).
        label: the ``policy`` column (default ``policy.name``).
    """

    seeds = [int(s) for s in world_seeds]
    step = batch if batch and batch > 0 else max(1, len(seeds))
    rows = []
    for i in range(0, len(seeds), step):
        chunk = seeds[i:i + step]
        res = run_missions(cfg, policy, design=design, segregated=segregated, world_seeds=chunk,
                           policy_seed=policy_seed, record_paths=False)
        lay = res.sim.layout
        for w, s, m in zip(res.world_seeds, res.sensor_seeds, res.metrics):
            rows.append({"policy": label or policy.name, "fusion": cfg.fusion.mode,
                         "segregated": bool(lay.segregated),
                         "design": _design_text(lay.design.as_vector()),
                         "world_seed": int(w), "sensor_seed": int(s),
                         "policy_seed": int(policy_seed),
                         "wall_ms": 1e3 * res.wall_time_s / len(chunk), **mission_row(m)})
    return rows


def setting_config(cfg: CSCConfig, s: Setting) -> CSCConfig:
    """The config a setting flies: ``cfg`` itself, or ``cfg`` with the setting's fusion mode
    (validated as a field of ``cfg``; the other sections are shared, not rebuilt)."""
    if s.fusion is None or s.fusion == cfg.fusion.mode:
        return cfg
    try:
        return CSCConfig.model_validate({**dict(cfg), "fusion": {**cfg.fusion.model_dump(), "mode": s.fusion}})
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, CSCConfig)) from None


class Prepared(NamedTuple):
    """A setting ready to fly: resolved, with its config, design and built policy."""

    setting: Setting
    cfg: CSCConfig
    design: DesignConfig
    policy: object


def prepare_settings(cfg: CSCConfig, settings: Sequence[Setting]) -> list[Prepared]:
    """Resolve every setting and build its config, design and policy once (a bad policy spec,
    fusion mode or design fails here, before any mission)."""
    out, configs, policies = [], {}, {}
    for s in settings:
        r = s.resolve(cfg)
        if r.fusion not in configs:
            configs[r.fusion] = setting_config(cfg, s)
        c = configs[r.fusion]
        if (s.policy, r.fusion) not in policies:  # settings that differ only in segregation or design share it
            policies[s.policy, r.fusion] = make_policy(s.policy, c)
        out.append(Prepared(r, c, design_from_vector(list(r.design)), policies[s.policy, r.fusion]))
    return out


#: per process: each run's settings ``(setting, config, design)`` and the policies built so far
_RUNS: dict = {}


def _open_run(run_id: str, flown: list, policies: Optional[dict] = None) -> None:
    """Pool initializer (and the in-process set-up): the run's settings, built policies."""
    _RUNS[run_id] = (flown, dict(policies or {}))


def _task(task) -> list[dict]:
    """One (setting, chunk of world seeds) -> rows; a worker builds each setting's policy once."""
    run_id, k, seeds, policy_seed, batch = task
    flown, policies = _RUNS[run_id]
    setting, cfg, design = flown[k]
    key = (setting.policy, setting.fusion)
    if key not in policies:
        policies[key] = make_policy(setting.policy, cfg)
    return fly(cfg, policies[key], seeds, design=design, segregated=setting.segregated,
               policy_seed=policy_seed, batch=batch, label=setting.policy)


def run_experiment(cfg: CSCConfig, settings: Sequence[Setting], world_seeds: Sequence[int], *,
                   policy_seed: int = DEFAULT_POLICY_SEED, workers: int = 1, batch: int = 10,
                   progress: bool = True, log: Callable[[str], None] = print) -> list[dict]:
    """Fly every setting on every world seed; rows in setting order, then world order.

    ``settings``: :class:`Setting` s, or what :func:`prepare_settings` made of them (a command
    prepares them before it opens its output folder). Each setting's config and policy are built
    once, before any mission; in-process runs fly those, and each pool worker builds a setting's
    policy once.
    ``workers`` is capped at the number of tasks and of CPUs (with a note to ``log``).

    Raises:
        ConfigError: no setting, no world, a bad policy spec, fusion mode or design.
    """
    if not settings:
        raise ConfigError("give at least one policy")
    seeds = [int(s) for s in world_seeds]
    if not seeds:
        raise ConfigError("--worlds must be >= 1")
    if batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {batch}")
    prepared = list(settings)
    if not all(isinstance(p, Prepared) for p in prepared):
        prepared = prepare_settings(cfg, prepared)
    flown = [(p.setting, p.cfg, p.design) for p in prepared]
    built = {(p.setting.policy, p.setting.fusion): p.policy for p in prepared}
    # tasks: each setting's worlds in chunks of `batch`, in this process or spread over the
    # workers; a task is small, so an interrupted run stops within a chunk (the queued ones are
    # cancelled) and the progress bar moves chunk by chunk
    chunks = [seeds[i:i + batch] for i in range(0, len(seeds), batch)]
    workers = cap_workers(workers, n_tasks=len(settings) * len(chunks),
                          note=log if progress else (lambda s: None))
    run_id = uuid.uuid4().hex
    tasks = [(run_id, k, c, int(policy_seed), batch) for k in range(len(flown)) for c in chunks]
    # in this process the policies built above fly; a worker starts with none
    init = (run_id, flown, built if workers == 1 else None)
    bar = tqdm(total=len(settings) * len(seeds), desc="missions", unit="mission",
               disable=not progress)
    keyed: list = []
    try:
        with TaskPool(workers, initializer=_open_run, initargs=init, warm_config=cfg) as pool:
            for i, r in enumerate(pool.imap(_task, tasks)):  # results come back in task order
                keyed.extend((i // len(chunks), row["world_seed"], row) for row in r)
                bar.update(len(r))
    finally:
        _RUNS.pop(run_id, None)
        bar.close()
    keyed.sort(key=lambda t: (t[0], t[1]))
    return [row for _, _, row in keyed]


# ----------------------------------------------------------------------------- summaries
GROUP_KEYS = ("policy", "fusion", "segregated", "design")


def summarise(rows: Sequence[dict], paper: bool = True, metrics=METRICS) -> list[dict]:
    """Mean, sd (ddof 1), min and max of every metric per setting (in first-seen order).

    ``paper``: attach the paper's f2 to the gradient / consensus rows (``paper_f2``).
    """

    def key(r):
        return tuple(r.get(k) for k in GROUP_KEYS)

    out = []
    for k in dict.fromkeys(key(r) for r in rows):
        sel = [r for r in rows if key(r) == k]
        pol, fu, seg, design = k
        s = {"policy": pol, "fusion": fu, "segregated": seg}
        if design is not None:
            s["design"] = design
        s.update({"n_worlds": len(sel), "n_agents": sel[0]["f1"],
                  "n_targets_mean": float(np.mean([r["n_targets"] for r in sel])),
                  "feasible_fraction": float(np.mean([r["feasible"] for r in sel])),
                  "paper_f2": (PAPER_F2[bool(seg)] if paper and fu == "consensus"
                               and str(pol).startswith("gradient") else None)})
        for m in metrics:
            v = np.array([r[m.name] for r in sel], dtype=float)
            s[f"{m.name}_mean"] = float(v.mean())
            s[f"{m.name}_sd"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
            s[f"{m.name}_min"] = float(v.min())
            s[f"{m.name}_max"] = float(v.max())
        if all("wall_ms" in r for r in sel):
            s["wall_ms_mean"] = float(np.mean([r["wall_ms"] for r in sel]))
        out.append(s)
    return out


def paired_ratios(rows: Sequence[dict]) -> list[dict]:
    """Per (policy, fusion, design): mean f2 segregated / not, paired over the same worlds."""
    out = []
    keys = dict.fromkeys((r["policy"], r["fusion"], r.get("design")) for r in rows)
    for pol, fu, design in keys:
        sel = [r for r in rows if (r["policy"], r["fusion"], r.get("design")) == (pol, fu, design)]
        seg = {r["world_seed"]: r["f2"] for r in sel if r["segregated"]}
        non = {r["world_seed"]: r["f2"] for r in sel if not r["segregated"]}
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


# ----------------------------------------------------------------------------- writers
def csv_text(rows: Sequence[dict], columns: Optional[Sequence[str]] = None,
             float_format: Optional[str] = None) -> str:
    """Rows as CSV text: the project's one CSV writer.

    Args:
        columns: default the union of the rows' keys in first-seen order (extra keys ignored).
        float_format: e.g. ``".10g"`` (default ``repr``, exact).
    """
    cols = list(columns) if columns else list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()

    def cell(v):
        if v is None:
            return ""
        if float_format and isinstance(v, float):
            return format(v, float_format)
        return v

    for r in rows:
        w.writerow({k: cell(r.get(k)) for k in cols})
    return buf.getvalue()


def write_csv(path: "str | Path", rows: Sequence[dict],
              columns: Optional[Sequence[str]] = None) -> Path:
    """Write rows as CSV, atomically."""
    write_text(path, csv_text(rows, columns))
    return Path(path)


def format_stat(s: dict, m: Metric, ranges: bool = True, percent: Optional[bool] = None) -> str:
    """``mean ± sd [min, max]`` of metric ``m`` in a summary row."""
    pct = m.percent if percent is None else percent
    scale, digits = (100.0, m.digits) if pct else (1.0, 3 if m.percent else m.digits)
    mean, sd = scale * s[f"{m.name}_mean"], scale * s[f"{m.name}_sd"]
    text = f"{mean:.{digits}f} ± {sd:.{digits}f}"
    if ranges:
        lo, hi = scale * s[f"{m.name}_min"], scale * s[f"{m.name}_max"]
        text += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return text


def markdown_table(summary: Sequence[dict], *, columns: Sequence[str] = ("policy", "fusion",
                   "segregation", "agents"), ranges: bool = True, percent: bool = True,
                   paper: bool = True, code_names: bool = False, metrics=METRICS) -> str:
    """The summary as one Markdown table: a row per setting, ``mean ± sd [min, max]`` cells.

    Args:
        columns: leading columns among policy, fusion, segregation, agents, worlds.
        ranges: add ``[min, max]`` to each cell.
        percent: f2 in % (else as a fraction with 3 digits).
        paper: add the paper's f2 column.
        code_names: policy names in backticks.
    """
    def lead(s, c):
        if c == "policy":
            return f"`{s['policy']}`" if code_names else str(s["policy"])
        if c == "segregation":
            return "yes (4 teams)" if s["segregated"] else "no (1 team)"
        if c == "agents":
            return str(s["n_agents"])
        if c == "worlds":
            return str(s["n_worlds"])
        return str(s[c])

    def label(m):
        return m.label if (percent or not m.percent) else m.name

    head = list(columns) + [label(m) for m in metrics[:1]] + (["paper f2 (%)"] if paper else []) \
        + [label(m) for m in metrics[1:]] + ["feasible"]
    align = ["---" if c in ("policy", "fusion", "segregation") else "---:" for c in columns]
    align += ["---"] * (len(head) - len(columns) - 1) + ["---:"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(align) + "|"]
    for s in summary:
        cells = [lead(s, c) for c in columns] + [format_stat(s, metrics[0], ranges, percent)]
        if paper:
            cells.append(f"{100 * s['paper_f2']:.2f}" if s.get("paper_f2") is not None else "")
        cells += [format_stat(s, m, ranges, percent) for m in metrics[1:]]
        cells.append(f"{100 * s['feasible_fraction']:.0f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def ratios_markdown(ratios: Sequence[dict]) -> str:
    """The paired segregated-vs-not table."""
    lines = ["| policy | fusion | f2 seg. (%) | f2 no seg. (%) | ratio | seg. - no seg. (points) "
             "| worlds where seg. wins |", "|---|---|---:|---:|---:|---|---:|"]
    for r in ratios:
        lines.append(f"| {r['policy']} | {r['fusion']} | {100 * r['f2_seg_mean']:.1f} "
                     f"| {100 * r['f2_noseg_mean']:.1f} | {r['ratio_of_means']:.2f} "
                     f"| {100 * r['diff_mean']:+.1f} ± {100 * r['diff_sd']:.1f} "
                     f"| {100 * r['seg_better_fraction']:.0f} % |")
    return "\n".join(lines) + "\n"


def run_info() -> dict:
    """Provenance stored in every JSON result."""


    return {"argv": list(sys.argv), "csc_env_version": csc_env.__version__,
            "python": platform.python_version(),
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def setting_dict(s: Setting) -> dict:
    return asdict(s)


# ----------------------------------------------------------------------------- evaluate
#: Table style of ``csc evaluate``: a row per policy, f2 as a fraction, mean ± sd.
EVALUATE_TABLE = dict(columns=("policy",), ranges=False, percent=False, paper=False,
                      code_names=True)


def check_held_out(world_seeds: Sequence[int]) -> list[int]:
    """``world_seeds`` as a list, or a one-line :class:`ConfigError`: none given, or a seed
    outside ``[0, 2**31)`` (seeds from ``2**31`` up are training worlds)."""
    seeds = [int(s) for s in world_seeds]
    if not seeds:
        raise ConfigError("--worlds must be >= 1, got 0")
    lo, hi = min(seeds), max(seeds)
    if lo < 0 or hi >= STREAM_SEED_FLOOR:
        raise ConfigError(f"world seeds {lo}..{hi} must lie in [0, {STREAM_SEED_FLOOR}) "
                          "(seeds from 2**31 up are training worlds)")
    return seeds


def evaluate_policies(cfg: CSCConfig, specs: Sequence, world_seeds: Sequence[int], *,
                      progress: bool = True, workers: int = 1,
                      policy_seed: int = DEFAULT_POLICY_SEED) -> dict:
    """Fly every policy on the same worlds (the config's design, fusion and segregation).

    ``specs``: policy specs, or what :func:`prepare_settings` made of their settings. World
    seeds must lie below ``2**31`` (seeds from there up are training worlds).

    Returns:
        ``{"rows": per-world dicts, "summary": per-policy dicts, "world_seeds": [...]}``.

    Raises:
        ConfigError (a ``ValueError``): no policy, no world, a seed reaching ``2**31``, or an
            unknown policy.
    """
    if not all(isinstance(s, Prepared) for s in specs):
        specs = [Setting(s.strip()) for s in specs if s.strip()]
    if not specs:
        raise ConfigError("--policies: give at least one policy, e.g. ppo:runs/x/best.zip,gradient")
    seeds = check_held_out(world_seeds)
    rows = run_experiment(cfg, specs, seeds, policy_seed=policy_seed,
                          workers=workers, batch=len(seeds), progress=progress)
    return {"rows": rows, "summary": summarise(rows, paper=False), "world_seeds": seeds}


def write_evaluation(result: dict, out: "str | Path", title: str = "",
                     info: Optional[dict] = None) -> Path:
    """Write ``per_world.csv``, ``summary.csv`` / ``.md`` / ``.json`` and ``evaluate.png``."""

    out = Path(out)
    write_csv(out / "per_world.csv", result["rows"])
    write_csv(out / "summary.csv", result["summary"])
    seeds = result["world_seeds"]
    md = (f"{title}\n\nWorld seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} worlds), mean ± sd.\n\n"
          if title else "") + markdown_table(result["summary"], **EVALUATE_TABLE)
    write_text(out / "summary.md", md)
    write_json(out / "summary.json", {"title": title, "world_seeds": seeds,
                                      "summary": result["summary"], "info": info or {}})
    plot_summary(result["summary"], result["rows"], out / "evaluate.png", by=None, title=title)
    return out
