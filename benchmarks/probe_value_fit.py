"""Probe: does the paper-scale student lose by its disagreements with the teacher, and does
learning the search's values, not its choices, help?

Expert iteration at paper scale (``configs/bc_exit_paper.yaml``) stops at about 1.1 nats of
held-out cross-entropy over 5 turn rates, and no input tried lowers it (``probe_evidence_fit.py``,
``probe_joint_fit.py``). One reading left: the teacher is often indifferent, several rates being
worth nearly the same, so its label is close to noise where the student disagrees, and what
matters is how much each rate is worth. This probe records that worth. The shipped
``learned_paper`` flies ``--missions`` training and ``--held-out`` missions of
``configs/paper_targets.yaml`` (the same missions and labels as the other two probes for the same
``--seed``); the team planner seeded by it labels a ``--keep`` fraction of the agent-steps, and
with each label go the search's *values*: per turn-rate level ``u``, what setting the UAV's next
``blocks[-1]`` steps (8 at paper scale) to ``u`` would change its team's planned score by, every
other plan kept (``PlannerPolicy.record_values``, ``team_move_values`` of the planner kernels), in
points of ``f2``.

It reports (``summary.json``) how the values spread (the gap between the best and the second
level, the share of states where the label is the best level), and the *regret* of an actor on
the held-out states: the value of the best level minus that of the actor's most likely level,
mean over the states, in points of ``f2`` per decision. Then it fits actors from
``learned_paper`` to the training states for ``--epochs`` epochs (Adam ``--lr``, batches of 512):

* ``labels``: cross-entropy to the teacher's labels (the expert iteration's fit);
* ``best``: cross-entropy to the best level by the values;
* ``soft_T``: cross-entropy to ``softmax(values / T)`` for each ``T`` of ``--temperatures`` (in
  points of ``f2``; default: a quarter of, one and four times the median gap of the training
  states).

Each fit's held-out cross-entropy (to the labels), agreement and regret by epoch go to
``fits.csv``; ``--fly W,...`` also flies ``learned_paper`` and each fitted actor (its last epoch)
on those worlds of ``--fly-config`` (each world its own sensor seed) and writes their f2.

    python benchmarks/probe_value_fit.py --out /tmp/value --fly 1000,1001,1002,1003  # ~25 min, one core
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from probe_evidence_fit import (add_label_arguments, label_missions, open_probe,  # noqa: E402
                                plot_fits, scored_epochs)


def softmax(v: np.ndarray, temperature: float) -> np.ndarray:
    """Rows of ``softmax(v / temperature)``."""
    z = v / temperature
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def value_stats(values: np.ndarray, labels: np.ndarray) -> dict:
    """How the values ``(n, L)`` (points of ``f2``) spread over the levels, and where the
    labels (level indices) sit among them."""
    s = np.sort(values, axis=1)
    gap = s[:, -1] - s[:, -2]
    lost = values.max(axis=1) - values[np.arange(len(values)), labels]
    q = lambda x: {f"q{p}": float(np.percentile(x, p)) for p in (10, 25, 50, 75, 90)}  # noqa: E731
    return {"states": int(len(values)),
            "gap_best_second": {"mean": float(gap.mean()), **q(gap)},
            "spread_best_worst": {"mean": float((s[:, -1] - s[:, 0]).mean()),
                                  **q(s[:, -1] - s[:, 0])},
            "label_is_best": float((lost <= 1e-12).mean()),
            "label_regret_mean": float(lost.mean()),
            "uniform_regret_mean": float((values.max(axis=1) - values.mean(axis=1)).mean())}


def score(policy, X, labels, values) -> dict:
    """Held-out cross-entropy to the labels, agreement, and the regret of the actor's most
    likely level and of its distribution (points of ``f2`` per decision)."""
    import torch

    from csc_train.bc.imitation import _actor_out

    with torch.no_grad():
        logits = _actor_out(policy, torch.as_tensor(X))
        t = torch.as_tensor(labels)
        ce = float(torch.nn.functional.cross_entropy(logits, t))
        choice = logits.argmax(-1).numpy()
        pi = torch.softmax(logits, -1).numpy()
    best = values.max(axis=1)
    return {"ce": ce, "agree": float((choice == labels).mean()),
            "regret_argmax": float((best - values[np.arange(len(values)), choice]).mean()),
            "regret_expected": float((best - (pi * values).sum(axis=1)).mean())}


def fit(name, policy, X, labels, probs, Xb, lb, vb, epochs, lr, seed) -> list:
    """Fit ``policy``'s actor to ``probs`` (soft) or ``labels`` (``probs`` None), one epoch at a
    time (:func:`probe_evidence_fit.scored_epochs`), scored on the held-out states before and
    after each: ``fits.csv`` rows."""
    # fit_actor's hard targets are the nearest of the evenly spaced rates: pass the level's
    y = labels * 2.0 / (policy.action_space.n - 1) - 1.0
    rows = []
    for e, loss, scores in scored_epochs(policy, X, y, epochs, lr, seed,
                                         lambda pol: score(pol, Xb, lb, vb), probs=probs):
        rows.append({"variant": name, "epoch": e, "train_loss": "" if loss is None else loss,
                     **scores})
        if e:
            print(f"{name} epoch {e}: train {loss:.4f} held-out ce {scores['ce']:.4f} agree "
                  f"{scores['agree']:.3f} regret {scores['regret_argmax']:.5f}", flush=True)
    return rows


def plot(folder: Path) -> Path:
    """``folder/fits.png``: held-out cross-entropy, agreement and regret by epoch."""
    return plot_fits(folder, (("ce", "held-out cross-entropy to the labels (nats)"),
                              ("agree", "held-out agreement with the labels"),
                              ("regret_argmax", "held-out regret of the argmax (f2 pts)")),
                     "paper scale: fitting the seeded planner's labels, or its values")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_label_arguments(ap)
    ap.add_argument("--temperatures", help="comma-separated T of the soft fits, in points of f2 "
                                           "(default: 0.25, 1 and 4 times the median gap)")
    ap.add_argument("--fly", metavar="W,W,...", help="fly learned_paper and each fitted actor on "
                                                     "these worlds")
    ap.add_argument("--fly-config", default="configs/paper.yaml")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)

    from csc_env.config import load_config
    from csc_train.bc.imitation import action_targets

    out, cfg, path, plain = open_probe(a)
    L = int(cfg.controller.planner_turns)
    if plain.action_space.n != L:
        ap.error(f"--init has {plain.action_space.n} turn rates, the planner {L} levels")
    t0 = time.perf_counter()
    sets = {}
    for name, (X, y) in label_missions(a, cfg, plain, plain, values=True).items():
        sets[name] = (X[:, :-L], action_targets(y, plain.action_space), X[:, -L:].astype(np.float64))
    label_s = time.perf_counter() - t0
    (Xtr, ltr, vtr), (Xte, lte, vte) = sets["train"], sets["held_out"]
    if not (np.isfinite(vtr).all() and np.isfinite(vte).all()):
        raise SystemExit("probe_value_fit: a state without the teacher's values")
    train_stats = value_stats(vtr, ltr)
    median_gap = train_stats["gap_best_second"]["q50"]
    temps = ([float(t) for t in a.temperatures.split(",")] if a.temperatures
             else [round(f * median_gap, 6) for f in (0.25, 1.0, 4.0)])
    summary = {"labels_s": round(label_s, 1), "train_rows": int(len(ltr)),
               "held_out_rows": int(len(lte)), "levels": L,
               "values_train": train_stats, "values_held_out": value_stats(vte, lte),
               "temperatures": temps, "variants": {}}
    print(json.dumps(summary, indent=2), flush=True)
    variants = {"labels": None, "best": np.eye(L)[vtr.argmax(axis=1)]}
    variants.update({f"soft_{t:g}": softmax(vtr, t) for t in temps})
    from stable_baselines3 import PPO

    rows, fitted = [], {}
    for name, probs in variants.items():
        model = PPO.load(path, device="cpu")
        mine = fit(name, model.policy, Xtr, ltr, probs, Xte, lte, vte, a.epochs, a.lr, a.seed)
        rows += mine
        fitted[name] = model
        summary["variants"][name] = {
            "start": {k: mine[0][k] for k in ("ce", "agree", "regret_argmax", "regret_expected")},
            "last": {k: mine[-1][k] for k in ("ce", "agree", "regret_argmax", "regret_expected")},
            "best_regret_argmax": min(r["regret_argmax"] for r in mine)}
    with open(out / "fits.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot(out)
    if a.fly:
        from csc_env.experiment.missions import run_missions
        from csc_train.sb3.policy import SB3Policy

        fly_cfg = load_config(a.fly_config)
        worlds = [int(w) for w in a.fly.split(",")]
        flown = {}
        for name, model in {"learned_paper": plain, **fitted}.items():
            res = run_missions(fly_cfg, SB3Policy(copy.deepcopy(model), name=name),
                               world_seeds=worlds, sensor_seeds=worlds, policy_seed=0,
                               record_paths=False)
            flown[name] = [round(100 * m.f2, 3) for m in res.metrics]
            print(name, flown[name], flush=True)
        base = np.array(flown["learned_paper"])
        summary["fly"] = {"config": a.fly_config, "worlds": worlds, "f2": flown,
                          "vs_learned_paper": {
                              n: {"mean": float(np.mean(np.array(v) - base)),
                                  "se": float(np.std(np.array(v) - base, ddof=1)
                                              / np.sqrt(len(v))) if len(v) > 1 else None,
                                  "ahead": int((np.array(v) > base).sum())}
                              for n, v in flown.items() if n != "learned_paper"}}
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "values_train"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
