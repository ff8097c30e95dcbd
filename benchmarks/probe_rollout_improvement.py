"""Probe: can rollouts of the clone itself improve it past its teacher on small (policy iteration)?

One round of rollout policy improvement (Bertsekas' rollout; approximate policy iteration,
Lagoudakis & Parr 2003) of the shipped clone ``bc_small`` on ``configs/small.yaml``:

1. the clone flies ``--missions`` training missions (worlds ``>= 2**31``), recording its actions;
2. at every ``--stride``-th step ``k`` of a mission and for each member ``m`` of the teams, 5
   branches are flown to ``t_f``: the recorded actions up to ``k``, member ``m`` of every team
   turning at one of the 5 rates at ``k`` (the others as recorded), the clone from ``k + 1`` on.
   All branches of a mission fly together as copies of one batch, with the mission's world and
   sensor seeds up to ``k``; after ``k`` each branch is flown with ``--noise-draws`` other sensor
   noise streams, the same for the 5 rates (common random numbers), and its outcome is the mean
   over them. The teams
   fly disjoint sub-areas on maps of their own, so one batch copy serves one branch of every team;
3. a UAV's label at ``k`` is the rate whose branch leaves its team's sub-area least uncertain at
   ``t_f``, if it beats the clone's own action by more than ``--margin`` standard errors of the
   difference paired by noise draw; otherwise the clone's own action;
4. the clone's actor is refitted on those labels (``csc_train.bc.imitation.fit_actor``, from its
   own weights), and both fly the held-out worlds 10000..10015. ``--rounds`` repeats 1 to 4 with
   the refitted clone.

    python benchmarks/probe_rollout_improvement.py             # about 10 minutes on one core
    python benchmarks/probe_rollout_improvement.py --save /tmp/improved.zip
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--missions", type=int, default=96)
    ap.add_argument("--stride", type=int, default=4)
    ap.add_argument("--noise-draws", type=int, default=6,
                    help="sensor-noise draws of each branch after its step (mean over them)")
    ap.add_argument("--margin", type=float, default=2.0,
                    help="a rate replaces the clone's own when its mean gain over the draws "
                         "exceeds MARGIN standard errors of the paired difference")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--eval-worlds", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", default=None, help="write the improved clone (an SB3 PPO zip) here")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO

    from csc_env.config import load_config
    from csc_env.core.simulation import Simulation, sensor_key
    from csc_env.envs.observation import ObservationBuilder
    from csc_env.experiment.missions import run_missions
    from csc_train.bc.imitation import action_targets, fit_actor
    from csc_train.shipped import shipped_checkpoint
    from csc_train.sb3.policy import SB3Policy
    from csc_train.sb3.vec_env import action_to_unit

    torch.set_num_threads(1)
    cfg = load_config("small")
    model = PPO.load(str(shipped_checkpoint("bc_small")), device="cpu")
    pol = SB3Policy(model, name="clone")
    env = cfg.env.model_copy(update=pol.observation)
    umax = float(cfg.uav.turn_rate_max_rad_s)
    space = model.policy.action_space
    n_act = int(space.n)
    levels = action_to_unit(np.arange(n_act), space) * umax  # the head's turn rates
    evals = list(range(10000, 10000 + args.eval_worlds))
    T, N = cfg.mission.n_steps, cfg.n_agents
    probe = Simulation(cfg, batch=1, record=False)  # the layout's teams
    members = [m[m >= 0] for m in probe.team_members]
    n_members = max(len(m) for m in members)

    def held_out() -> float:
        res = run_missions(cfg, pol, world_seeds=evals, record_paths=False)
        return 100 * float(np.mean([m.f2 for m in res.metrics]))

    def fly(seeds):
        """The clone's missions: observations (B, T, N, D) and turn rates (B, T, N)."""
        sim = Simulation(cfg, batch=len(seeds), record=False)
        sim.reset(world_seeds=seeds, sensor_seeds=seeds)
        builder = ObservationBuilder(sim, env, speed_max=pol.speed_max)
        xs, us = [], []
        while not sim.done:
            x = builder.build()
            u = pol.act(sim, x)
            xs.append(x.copy())
            us.append(u)
            sim.step(u)
        return np.stack(xs, 1), np.stack(us, 1)

    def labels(seed, u_rec):
        """Improved labels (K, N) at the branch steps of one mission."""
        ks = list(range(0, T, args.stride))
        R = args.noise_draws
        nb = len(ks) * n_members * n_act * R  # copies: (branch step, member, rate, draw)
        sim = Simulation(cfg, batch=nb, record=False)
        sim.reset(world_seeds=[seed] * nb, sensor_seeds=[seed] * nb)
        builder = ObservationBuilder(sim, env, speed_max=pol.speed_max)
        kb = np.repeat(ks, n_members * n_act * R)
        mb = np.tile(np.repeat(np.arange(n_members), n_act * R), len(ks))
        ab = np.tile(np.repeat(np.arange(n_act), R), len(ks) * n_members)
        rb = np.tile(np.arange(R), len(ks) * n_members * n_act)
        # after its branch step a copy senses with the draw's own noise, shared by the 5 rates
        future = np.array([sensor_key(seed + 7919 * (r + 1)) for r in range(R)], dtype=np.uint64)
        while not sim.done:
            s = sim.k
            first = kb == s - 1
            sim.keys[first] = future[rb[first]]
            u = pol.act(sim, builder.build())
            before = kb >= s
            u[before] = u_rec[s]  # the recorded prefix (and step k itself, before the branch)
            for c in np.flatnonzero(kb == s):
                for team in members:
                    if mb[c] < len(team):
                        u[c, team[mb[c]]] = levels[ab[c]]
            sim.step(u)
        phi = sim.team_uncertainty()
        sums = sim._team_sums(phi)  # (nb, teams): each team's uncertainty left on its sub-area
        out = np.empty((len(ks), N))
        own_index = action_targets(u_rec / umax, space)  # (T, N) the clone's own rates
        for i, k in enumerate(ks):
            for t, team in enumerate(members):
                for m, agent in enumerate(team):
                    rows = (kb == k) & (mb == m)
                    draws = sums[rows, t].reshape(n_act, R)  # per rate and noise draw
                    own = int(own_index[k, agent])
                    best = int(np.argmin(draws.mean(1)))
                    d = draws[best] - draws[own]  # paired by the draw
                    clear = R > 1 and d.mean() < -args.margin * d.std(ddof=1) / np.sqrt(R)
                    out[i, agent] = levels[best if clear else own]
        return ks, out

    t0 = time.perf_counter()
    print(f"clone before: held-out f2 {held_out():.1f}", flush=True)
    for r in range(args.rounds):
        X, Y, changed = [], [], 0
        base = 2 ** 31 + 104729 * (args.seed + 1) + 1000 * r
        for start in range(0, args.missions, 16):
            seeds = [base + start + i for i in range(min(16, args.missions - start))]
            xs, us = fly(seeds)
            for b, seed in enumerate(seeds):
                ks, lab = labels(seed, us[b])
                X.append(xs[b, ks].reshape(-1, xs.shape[-1]))
                Y.append((lab / umax).reshape(-1))
                changed += int(np.sum(~np.isclose(lab, us[b, ks])))
        X, Y = np.concatenate(X).astype(np.float32), np.concatenate(Y).astype(np.float32)
        losses = fit_actor(model.policy, X, Y, epochs=args.epochs, batch_size=512,
                           learning_rate=args.lr, seed=args.seed + r)
        pol = SB3Policy(model, name="clone")
        print(f"round {r}: {len(Y)} labels, {100 * changed / len(Y):.0f} % changed by the "
              f"rollouts, loss {losses[0]:.3f} -> {losses[-1]:.3f}; held-out f2 {held_out():.1f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    if args.save:
        from pathlib import Path

        from csc_train.sb3.ppo import save_model

        save_model(model, Path(args.save))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
