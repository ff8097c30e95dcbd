"""Probe: is the paper-scale teacher predictable once a UAV knows its teammates' choices?

Expert iteration at paper scale (``configs/bc_exit_paper.yaml``) stops at a label loss of about
1 nat over 5 turn rates, and no input of one UAV's own (its last turn, its nearest teammates'
positions, headings and last turns, the team's looks: ``probe_evidence_fit.py``) lowers it. The
teacher plans a team's members together, so what stays unpredictable may be the joint plan:
which member takes which part. This probe measures how much of the loss that is. The shipped
``learned_paper`` flies ``--missions`` training and ``--held-out`` missions of
``configs/paper_targets.yaml``; the team planner seeded by it labels every agent-step of which
a ``--keep`` fraction is kept, with the observation and the ``teammates=--mates`` part; with
each kept agent-step go the *teacher's labels at the same step* of teammates:

* ``all``: the ``--mates`` nearest teammates, whatever their index: ``present, forward, right,
  cos dpsi, sin dpsi, label`` each (the ``teammates`` geometry, ``docs/env.md``; ``label`` the
  teammate's turn rate this step over ``psi_dot_max``). A bound: no policy can read all of them
  at once, since each teammate's choice would depend on this UAV's;
* ``causal``: the same of the ``--mates`` nearest teammates of *lower index* only: what a team
  policy choosing its members' turns one after another, in index order, would know.

The actors fitted (``learned_paper`` widened with the parts at weight 0, so each starts as the
shipped policy; Adam ``--lr``, batches of 512, ``--epochs`` epochs, scored on the held-out
missions by cross-entropy in nats and agreement with the teacher):

* ``init+teammates``: the observation with the teammates part (the last probe's best, 1.118);
* ``init+teammates+labels_all`` and ``init+teammates+labels_causal``.

``--teacher replan`` drops the planner's plan at every step (``PlannerPolicy.replan``): the seed
policy is flown forward from the present state and searched afresh, so the label is a function
of the present state (about 40 s a paper mission instead of 14).

    python benchmarks/probe_joint_fit.py --out /tmp/joint     # about 15 min on one core
    python benchmarks/probe_joint_fit.py --far 4 --no-labels --out /tmp/far

``--far S`` also records ``far_window``: the UAV's map farther out, a heading-up ``--far-window``
square sampled every ``S`` cells of the map pooled in ``S x S`` blocks (the planner plans 56
steps, 4 km, ahead; the window sees 0.5 km each way, the coarse map is in the world's frame),
and fits ``init+teammates+far``.

Writes ``fits.csv``, ``summary.json`` and ``fits.png`` to ``--out`` (as ``probe_evidence_fit``).
``--fly 1000,1001`` instead flies the student and both teachers on those worlds (each world its
own sensor seed) and writes their f2 to ``fly.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from probe_evidence_fit import (add_label_arguments, fit_and_score, label_missions,  # noqa: E402
                                open_probe, write_fits)

LABEL_FLOATS = 6  # present, forward, right, cos dpsi, sin dpsi, label


def mate_labels(sim, labels: np.ndarray, n: int, causal: bool, offset_unit: float,
                umax: float) -> np.ndarray:
    """``(B, N, n * 6)``: per UAV its ``n`` nearest teammates (lower index only with
    ``causal``; ties to the lower index) as ``present, forward, right, cos dpsi, sin dpsi,
    label / umax``, the ``teammates`` geometry with this step's teacher label in place of the
    last turn; empty slots all zeros."""
    B, N = sim.heading.shape
    team = sim.layout.team_of_agent
    pos, psi = sim.pos, sim.heading
    out = np.zeros((B, N, n, LABEL_FLOATS))
    for i in range(N):
        mates = np.flatnonzero((team == team[i]) & (np.arange(N) != i))
        if causal:
            mates = mates[mates < i]
        if not len(mates):
            continue
        d = pos[:, mates, :] - pos[:, i, None, :]  # (B, M, 2)
        dist = np.hypot(d[..., 0], d[..., 1])
        order = np.argsort(dist, axis=1, kind="stable")[:, :n]  # (B, m)
        bi = np.arange(B)[:, None]
        ex, ey = d[bi, order, 0], d[bi, order, 1]
        c, s = np.cos(psi[:, i])[:, None], np.sin(psi[:, i])[:, None]
        j = mates[order]
        dpsi = psi[bi, j] - psi[:, i, None]
        m = order.shape[1]
        out[:, i, :m] = np.stack([np.ones_like(ex), (ex * c + ey * s) / offset_unit,
                                  (ex * s - ey * c) / offset_unit, np.cos(dpsi), np.sin(dpsi),
                                  labels[bi, j] / umax], axis=-1)
    return out.reshape(B, N, n * LABEL_FLOATS)


def far_window(sim, K: int, S: int) -> np.ndarray:
    """``(B, N, 2 K^2)``: per UAV a ``K x K`` heading-up window (rows ahead first, as
    ``window``) sampled every ``S`` cells of its map pooled in ``S x S`` blocks: the block's mean
    uncertainty inside the team's sub-area (0 elsewhere) and the block's share in the sub-area;
    0 outside the region. ``S = 4``, ``K = 21`` sees 84 cells (4.2 km at paper scale) ahead."""
    g = sim.grid
    B, N = sim.heading.shape
    ny, nx = sim.phi.shape[-2:]
    my, mx = ny // S, nx // S
    team = sim.layout.team_of_agent
    rects = sim.layout.rects
    iy, ix = np.mgrid[0:ny, 0:nx]
    pooled = {}
    for t in np.unique(team):
        x0, x1, y0, y1 = rects[t]
        inside = ((ix >= x0) & (ix < x1) & (iy >= y0) & (iy < y1))[: my * S, : mx * S]
        share = inside.reshape(my, S, mx, S).mean(axis=(1, 3))
        for m in np.unique(sim.map_of_agent[team == t]):
            phi = sim.phi[:, m, : my * S, : mx * S] * inside
            pooled[t, m] = (phi.reshape(B, my, S, mx, S).mean(axis=(2, 4)), share)
    half = (K - 1) // 2
    r, col = np.mgrid[0:K, 0:K]
    f, sd = (half - r) * S * g.dx, (col - half) * S * g.dx  # metres ahead and to the right
    c, s = np.cos(sim.heading)[..., None, None], np.sin(sim.heading)[..., None, None]
    px = sim.pos[..., 0, None, None] + f * c + sd * s
    py = sim.pos[..., 1, None, None] + f * s - sd * c
    jx, jy = np.floor(px / (S * g.dx)).astype(int), np.floor(py / (S * g.dy)).astype(int)
    valid = (px >= 0) & (py >= 0) & (jx < mx) & (jy < my)
    jx, jy = np.where(valid, jx, 0), np.where(valid, jy, 0)
    out = np.zeros((B, N, 2, K, K))
    bi = np.arange(B)[:, None, None]
    for i in range(N):
        phi, share = pooled[team[i], sim.map_of_agent[i]]
        out[:, i, 0] = np.where(valid[:, i], phi[bi, jy[:, i], jx[:, i]], 0.0)
        out[:, i, 1] = np.where(valid[:, i], share[jy[:, i], jx[:, i]], 0.0)
    return out.reshape(B, N, 2 * K * K)


def append_zero_inputs(model, n_old: int, extra: int) -> None:
    """Widen every Linear layer reading the ``n_old`` observation floats by ``extra`` inputs at
    weight 0 (in place): the network computes what it did on the old inputs."""
    import torch

    for name, mod in list(model.policy.named_modules()):
        for child_name, child in list(mod.named_children()):
            if isinstance(child, torch.nn.Linear) and child.in_features == n_old:
                wide = torch.nn.Linear(n_old + extra, child.out_features,
                                       bias=child.bias is not None, dtype=child.weight.dtype)
                with torch.no_grad():
                    wide.weight.zero_()
                    wide.weight[:, :n_old] = child.weight
                    if child.bias is not None:
                        wide.bias.copy_(child.bias)
                setattr(mod, child_name, wide)
    # the optimiser SB3 built holds the old parameters; fit_actor makes its own
    model.policy.optimizer = None


def fly_teachers(cfg, model, worlds) -> dict:
    """f2 (%) of the student ``model`` and of the planner seeded by it, keeping its plan and
    planning afresh every step, on ``worlds`` (each world its own sensor seed), flown by the
    project's mission runner."""
    from csc_baselines.planner import PlannerPolicy
    from csc_env.experiment.missions import run_missions
    from csc_train.sb3.policy import SB3Policy

    out = {}
    for who in ("student", "carried", "replan"):
        if who == "student":
            pol = SB3Policy(model, name="student")
        else:
            pol = PlannerPolicy.from_config(cfg, seed_policy=SB3Policy(model, name="seed"))
            pol.replan = who == "replan"
        res = run_missions(cfg, pol, world_seeds=worlds, sensor_seeds=worlds, policy_seed=0,
                           record_paths=False)
        out[who] = {"f2": [round(100 * m.f2, 2) for m in res.metrics],
                    "wall_s": round(res.wall_time_s, 1)}
        print(who, out[who], flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_label_arguments(ap)
    ap.add_argument("--mates", type=int, default=4)
    ap.add_argument("--teacher", choices=("carried", "replan"), default="carried",
                    help="carried: the planner as expert iteration uses it (its plan kept from "
                         "step to step); replan: the plan dropped at every step and searched "
                         "afresh from the seed policy's rollout (a teacher of the present state)")
    ap.add_argument("--far", type=int, default=0, metavar="S",
                    help="also record far_window sampled every S cells (0: not) and fit "
                         "init+teammates+far")
    ap.add_argument("--far-window", type=int, default=21, metavar="K")
    ap.add_argument("--no-labels", action="store_true",
                    help="fit neither labels_all nor labels_causal")
    ap.add_argument("--out", required=True)
    ap.add_argument("--fly", metavar="W,W,...",
                    help="fly the student and both teachers on these worlds, write fly.json to "
                         "--out, and stop")
    a = ap.parse_args(argv)

    from stable_baselines3 import PPO

    from csc_train.sb3.widen import widen_observation, widened_space

    out, cfg, path, plain = open_probe(a)
    add = {"obs_teammates": a.mates}

    def widened():
        m = PPO.load(path, device="cpu")
        widen_observation(m, add, widened_space(cfg, m, add))
        return m

    if a.fly:
        flown = fly_teachers(cfg, plain, [int(w) for w in a.fly.split(",")])
        (out / "fly.json").write_text(json.dumps(flown, indent=2) + "\n")
        return 0
    wide = widened()
    n_obs = int(wide.observation_space.shape[0])
    umax = float(cfg.uav.turn_rate_max_rad_s)
    t0 = time.perf_counter()

    def extras(sim, label):  # the teammates' labels (all, then causal), then the far window
        z = [mate_labels(sim, label, a.mates, causal, offset_unit, umax)
             for causal in (False, True)]
        if a.far:
            z.append(far_window(sim, a.far_window, a.far))
        return np.concatenate(z, axis=-1)

    offset_unit = ((int(wide.csc_observation["obs_window"]) - 1) // 2) * cfg.region.cell_dx_m
    extra = a.mates * LABEL_FLOATS
    sets = {}
    for name, (X, y) in label_missions(a, cfg, plain, wide, a.teacher == "replan",
                                       extras).items():
        X, A, C, F = np.split(X, np.cumsum([n_obs, extra, extra]), axis=1)
        sets[name] = (X, y, A, C, F if a.far else None)
    label_s = time.perf_counter() - t0
    (Xtr, ytr, Atr, Ctr, Ftr), (Xte, yte, Ate, Cte, Fte) = sets["train"], sets["held_out"]
    variants = {"init+teammates": (0, Xtr, Xte)}
    if not a.no_labels:
        variants["init+teammates+labels_all"] = (extra, np.hstack([Xtr, Atr]),
                                                 np.hstack([Xte, Ate]))
        variants["init+teammates+labels_causal"] = (extra, np.hstack([Xtr, Ctr]),
                                                    np.hstack([Xte, Cte]))
    if a.far:
        variants["init+teammates+far"] = (Ftr.shape[1], np.hstack([Xtr, Ftr]),
                                          np.hstack([Xte, Fte]))
    rows = []
    summary = {"teacher": a.teacher, "far": a.far, "far_window": a.far_window,
               "labels_s": round(label_s, 1), "train_rows": int(len(ytr)),
               "held_out_rows": int(len(yte)), "mates": a.mates, "variants": {},
               "causal_slots_filled_mean": float((Ctr[:, ::LABEL_FLOATS] > 0).sum(1).mean())}
    for name, (n_extra, Xa, Xb) in variants.items():
        model = widened()
        if n_extra:
            append_zero_inputs(model, n_obs, n_extra)
        mine, summary["variants"][name] = fit_and_score(name, model.policy, Xa, ytr, Xb, yte,
                                                        a.epochs, a.lr, a.seed)
        rows += mine
    write_fits(out, rows, summary, t0)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
