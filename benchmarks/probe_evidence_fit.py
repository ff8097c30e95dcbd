"""Probe: is the paper-scale teacher of expert iteration predictable from what the student sees?

The paper-scale expert iteration (``configs/bc_exit_paper.yaml``) ends with a label loss of 0.97
nats over 5 turn rates (0.19 on the small config). This probe asks whether the observation is
what limits it, with the team's evidence (``env.obs_evidence``, ``docs/env.md``) as the candidate
input: the shipped ``learned_paper`` flies ``--missions`` training missions of
``configs/paper_targets.yaml`` and ``--held-out`` more, the team planner seeded by it (the world's
belief, the teacher of that config) labels a ``--keep`` fraction of the agent-steps, and the
observations are recorded with the evidence part (the plain observation is its first 1834
floats). Then four actors are fitted to the same training labels for ``--epochs`` epochs (Adam,
``--lr``, batches of 512) and scored on the held-out labels (cross-entropy, nats, and agreement):

* ``init``: ``learned_paper`` on the plain observation (the expert iteration's fit);
* ``init+evidence``: ``learned_paper`` widened with the evidence at weight 0;
* ``fresh`` and ``fresh+evidence``: the same networks with every weight drawn afresh.

``--parts`` records other optional parts too (``last_turn``, ``teammates=N``, ``evidence``) and
``--variants`` names the actors fitted (``none`` or ``+``-joined parts; ``--no-fresh``: the
widened init only). The same ``--seed`` flies and labels the same missions whatever the parts.

    python benchmarks/probe_evidence_fit.py --out /tmp/evfit     # about 12 min on one core
    python benchmarks/probe_evidence_fit.py --parts last_turn,teammates=4,evidence --no-fresh \
        --variants none,last_turn,last_turn+teammates,last_turn+teammates+evidence --out /tmp/parts

Writes ``fits.csv`` (variant, epoch, train loss, held-out loss, held-out agreement),
``summary.json`` and ``fits.png`` (the held-out loss by epoch) to ``--out``; ``--replot DIR``
draws ``fits.png`` again from ``DIR/fits.csv``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import time
from pathlib import Path

import numpy as np


def held_out_score(policy, X, y) -> tuple[float, float]:
    """Cross-entropy (nats) and agreement of the actor's logits with the labels ``y``."""
    import torch

    from csc_train.bc.imitation import _actor_out, action_targets

    with torch.no_grad():
        logits = _actor_out(policy, torch.as_tensor(X))
        t = torch.as_tensor(action_targets(y, policy.action_space))
        ce = float(torch.nn.functional.cross_entropy(logits, t))
        agree = float((logits.argmax(-1) == t).float().mean())
    return ce, agree


def scored_epochs(policy, Xa, ya, epochs: int, lr: float, seed: int, score, probs=None):
    """Fit the actor of ``policy`` to ``(Xa, ya)`` (or to the soft targets ``probs``,
    :func:`csc_train.bc.imitation.fit_actor`) one epoch at a time (Adam ``lr``, batches of 512,
    epoch ``e`` shuffled by ``seed + e``); yield ``(epoch, train loss, score(policy))`` before the
    first epoch (epoch 0, loss ``None``) and after each."""
    from csc_train.bc.imitation import fit_actor

    policy.set_training_mode(False)
    yield 0, None, score(policy)
    for e in range(1, epochs + 1):
        loss = fit_actor(policy, Xa, ya, 1, 512, lr, seed + e, probs=probs)[0]
        policy.set_training_mode(False)
        yield e, loss, score(policy)


def fit_and_score(name: str, policy, Xa, ya, Xb, yb, epochs: int, lr: float,
                  seed: int) -> tuple[list, dict]:
    """Fit the actor of ``policy`` to ``(Xa, ya)`` (:func:`scored_epochs`), scoring it on
    ``(Xb, yb)`` before and after each epoch: the variant's rows of ``fits.csv`` and its entry of
    ``summary.json``."""
    rows = []
    for e, loss, (ce, agree) in scored_epochs(policy, Xa, ya, epochs, lr, seed,
                                              lambda pol: held_out_score(pol, Xb, yb)):
        rows.append([name, e, "" if loss is None else loss, ce, agree])
        if e:
            print(f"{name} epoch {e}: train {loss:.4f} held-out {ce:.4f} agree {agree:.3f}",
                  flush=True)
    return rows, {"held_out_ce_start": rows[0][3], "held_out_ce_last": ce,
                  "held_out_ce_best": min(r[3] for r in rows), "agreement_start": rows[0][4],
                  "agreement_last": agree, "agreement_best": max(r[4] for r in rows)}


def write_fits(out: Path, rows: list, summary: dict, t0: float) -> None:
    """Write ``fits.csv``, ``summary.json`` (with the wall time since ``t0``) and ``fits.png``
    to ``out``, and print the summary."""
    with open(out / "fits.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "epoch", "train_loss", "held_out_ce", "held_out_agreement"])
        w.writerows(rows)
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_fits(out)
    print(json.dumps(summary, indent=2))


#: the columns of ``fits.csv`` that :func:`plot_fits` draws by default, with their axis labels
FIT_COLUMNS = (("held_out_ce", "held-out cross-entropy (nats, 5 rates)"),
               ("held_out_agreement", "held-out agreement with the teacher"))


def plot_fits(folder: Path, columns=FIT_COLUMNS,
              title: str = "paper scale: fitting the seeded planner's labels with other inputs") -> Path:
    """``folder/fits.png``: each of ``columns`` of ``folder/fits.csv`` (``(column, axis label)``)
    by epoch, one line a variant (dashed: fresh weights)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(open(folder / "fits.csv")))
    fig, axes = plt.subplots(1, len(columns), figsize=(5 * len(columns), 3.8))
    for name in dict.fromkeys(r["variant"] for r in rows):
        mine = [r for r in rows if r["variant"] == name]
        ep = [int(r["epoch"]) for r in mine]
        style = "--" if name.startswith("fresh") else "-"
        for ax, (key, _) in zip(axes, columns):
            ax.plot(ep, [float(r[key]) for r in mine], style, label=name)
    for ax, (_, label) in zip(axes, columns):
        ax.set(xlabel="epoch", ylabel=label)
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    path = folder / "fits.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def add_label_arguments(ap: argparse.ArgumentParser) -> None:
    """The flags of the missions flown and labelled, and of the fit, shared by the label-fit
    probes."""
    ap.add_argument("--config", default="configs/paper_targets.yaml")
    ap.add_argument("--init", default="learned_paper")
    ap.add_argument("--missions", type=int, default=32)
    ap.add_argument("--held-out", type=int, default=8)
    ap.add_argument("--copies", type=int, default=8)
    ap.add_argument("--keep", type=float, default=0.25)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--seed", type=int, default=7)


def label_missions(a, cfg, seed_model, student_model, replan: bool = False,
                   extras=None, values: bool = False) -> dict:
    """``{"train": (X, y), "held_out": (X, y)}``: ``--missions`` training and ``--held-out``
    missions (world indices from 0 and from 10 000 of the ``--seed`` stream, ``--copies`` at a
    time) flown by ``student_model`` with its observation, a ``--keep`` fraction of their
    agent-steps labelled by the planner seeded by ``seed_model`` (``replan``: planning afresh
    every step); ``extras`` as :func:`csc_train.bc.imitation.collect`'s. ``values``: the last
    ``planner_turns`` columns of ``X`` (after any ``extras``) are the teacher's values of each
    turn-rate level (``PlannerPolicy.last_values``) in points of ``f2``: 100 / the region's
    uncertainty at the start."""
    from csc_baselines.planner import PlannerPolicy
    from csc_env.core.simulation import episode_seeds
    from csc_train.bc.imitation import collect
    from csc_train.sb3.policy import SB3Policy

    rng = np.random.default_rng(a.seed)
    t0 = time.perf_counter()
    sets = {}
    for name, n, first in (("train", a.missions, 0), ("held_out", a.held_out, 10_000)):
        xs, ys = [], []
        for start in range(0, n, a.copies):
            seeds = [episode_seeds(a.seed, first + e) for e in range(start, min(n, start + a.copies))]
            teacher = PlannerPolicy.from_config(cfg, seed_policy=SB3Policy(seed_model, name="seed"))
            teacher.replan = replan
            teacher.record_values = values
            X, y, _ = collect(cfg, dict(student_model.csc_observation), teacher,
                              [w for w, _ in seeds], [z for _, z in seeds],
                              student=SB3Policy(student_model, name="student"), keep=a.keep,
                              rng=rng, speed_max=seed_model.csc_normalisation["speed_max"],
                              extras=_with_values(extras, teacher) if values else extras)
            xs.append(X)
            ys.append(y)
            print(f"{name}: {start + len(seeds)}/{n} missions, {time.perf_counter() - t0:.0f} s",
                  flush=True)
        sets[name] = (np.concatenate(xs), np.concatenate(ys))
    return sets


def _with_values(extras, teacher):
    """``extras`` followed by ``teacher.last_values`` in points of ``f2``."""
    def columns(sim, label):
        v = 100.0 * teacher.last_values / sim.region_phi_sum0[:, None, None]
        return v if extras is None else np.concatenate([extras(sim, label), v], axis=-1)
    return columns


def open_probe(a) -> tuple:
    """One torch thread; ``(out folder, made; the config; the init checkpoint's path; the init
    loaded)`` from the flags of :func:`add_label_arguments` and ``--out``."""
    import torch
    from stable_baselines3 import PPO

    from csc_env.config import load_config
    from csc_train.shipped import resolve_checkpoint

    torch.set_num_threads(1)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = str(resolve_checkpoint(a.init))
    return out, load_config(a.config), path, PPO.load(path, device="cpu")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_label_arguments(ap)
    ap.add_argument("--parts", default="evidence",
                    help="the optional parts recorded, comma-separated: last_turn, teammates=N, "
                         "evidence")
    ap.add_argument("--variants", default="none,evidence",
                    help="the actors fitted, comma-separated: none (the plain observation) or "
                         "'+'-joined parts among --parts")
    ap.add_argument("--no-fresh", action="store_true",
                    help="fit the widened init only, not the same networks with fresh weights")
    ap.add_argument("--out")
    ap.add_argument("--replot", metavar="DIR", help="draw DIR/fits.png from DIR/fits.csv, and stop")
    a = ap.parse_args(argv)
    if a.replot:
        print(plot_fits(Path(a.replot)))
        return 0
    if not a.out:
        ap.error("--out is required (or --replot DIR)")

    import torch
    from stable_baselines3 import PPO

    from csc_train.sb3.widen import widen_observation, widened_space

    out, cfg, path, plain = open_probe(a)
    parts = {}  # part name -> (env field, value), in the observation's order
    for item in a.parts.split(","):
        name, _, value = item.partition("=")
        parts[name] = (f"obs_{name}", int(value) if value else True)
    order = [p for p in ("last_turn", "teammates", "evidence") if p in parts]
    if len(order) != len(parts):
        ap.error(f"--parts: one of last_turn, teammates=N, evidence, got {a.parts!r}")
    K = int(plain.csc_observation["obs_window"])
    width = {"last_turn": 1, "teammates": 6 * int(parts.get("teammates", (0, 0))[1]),
             "evidence": K * K}
    n_plain = int(plain.observation_space.shape[0])

    def widened(names):
        m = PPO.load(path, device="cpu")
        add = {parts[p][0]: parts[p][1] for p in names}
        if add:
            widen_observation(m, add, widened_space(cfg, m, add))
        return m

    def columns(names):
        cols, j = [np.arange(n_plain)], n_plain
        for p in order:
            if p in names:
                cols.append(np.arange(j, j + width[p]))
            j += width[p]
        return np.concatenate(cols)

    wide = widened(order)  # records every part; flies as the init does
    t0 = time.perf_counter()
    sets = label_missions(a, cfg, plain, wide)
    label_s = time.perf_counter() - t0
    (Xtr, ytr), (Xte, yte) = sets["train"], sets["held_out"]

    def fresh(model):
        m = copy.deepcopy(model)
        gen_state = torch.random.get_rng_state()
        torch.manual_seed(a.seed)
        for mod in m.policy.modules():
            if isinstance(mod, torch.nn.Linear):
                mod.reset_parameters()
        torch.random.set_rng_state(gen_state)
        return m

    variants = {}
    for v in a.variants.split(","):
        names = [] if v == "none" else v.split("+")
        if any(p not in parts for p in names):
            ap.error(f"--variants: {v!r} names a part not in --parts {a.parts!r}")
        label = "+".join(["init"] + names)
        variants[label] = (widened(names), columns(names))
    if not a.no_fresh:
        variants.update({label.replace("init", "fresh", 1): (fresh(m), cols)
                         for label, (m, cols) in list(variants.items())})
    rows, summary = [], {"labels_s": round(label_s, 1), "train_rows": int(len(ytr)),
                         "held_out_rows": int(len(yte)), "parts": a.parts, "variants": {}}
    for name, (model, cols) in variants.items():
        mine, summary["variants"][name] = fit_and_score(
            name, model.policy, Xtr[:, cols], ytr, Xte[:, cols], yte, a.epochs, a.lr, a.seed)
        rows += mine
    write_fits(out, rows, summary, t0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
