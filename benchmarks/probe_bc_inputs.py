"""Probe: would another observation let a clone of the team planner get closer to it on small?

A quick, self-contained DAgger of ``planner`` on ``configs/small.yaml`` with a plain torch MLP
(``[128, 128]`` tanh, 5 discrete turn rates: the network of ``configs/bc_small.yaml``), so that
inputs the env does not offer can be tried without changing it:

* ``--window K``: the heading-up window of ``K x K`` cells (21 in the shipped clone; 41 sees the
  whole 20 x 20-cell sub-area from anywhere in it);
* ``--prev-action``: the UAV's own last turn rate, one-hot, appended to the observation (the
  planner flies blocks of equal turn rates, so its next action repeats its last one 69 % of the
  time, which the observation does not show);
* ``--teammate-obs``: the teammate's whole observation appended to the UAV's own (teams of 2:
  the planner plans both members together);
* ``--chunk H`` (``--exec ensemble|commit``): targets the planner's next ``H`` planned turn rates,
  flown as a temporal ensemble or chunk by chunk (what ``bc.chunk`` builds for ``csc train``);
* ``--teacher replan``: the planner planning every step afresh, a teacher without memory
  (``--fly-teachers N`` flies both teachers on worlds 1000.. and trains nothing).

Round 0: the planner flies ``--episodes`` training missions; then ``--rounds`` DAgger rounds of
``--dagger-episodes`` missions flown by the student and labelled by the planner; after each round
the student flies the held-out worlds 10000..10015. Training worlds are ``>= 2**31``.

    python benchmarks/probe_bc_inputs.py                    # the shipped inputs (21 x 21)
    python benchmarks/probe_bc_inputs.py --prev-action
    python benchmarks/probe_bc_inputs.py --window 41
    python benchmarks/probe_bc_inputs.py --agreement         # the planner's repeats, the clone's agreement

``--agreement`` trains nothing: the planner flies worlds 5000..5015 and the script prints how
often its action repeats its last one and how often the shipped clone ``bc_small`` (its
deterministic action on the same observation) agrees with it, at the planner's repeats and
switches. The probes take about 8 to 15 minutes on one core (the planner's labels are most of it).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--window", type=int, default=21)
    ap.add_argument("--prev-action", action="store_true")
    ap.add_argument("--episodes", type=int, default=128)
    ap.add_argument("--dagger-episodes", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--eval-worlds", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agreement", action="store_true")
    ap.add_argument("--chunk", type=int, default=1,
                    help="predict the planner's next CHUNK planned turn rates (action chunking)")
    ap.add_argument("--exec", dest="execute", choices=("ensemble", "commit"), default="ensemble",
                    help="with --chunk: average every prediction made for a step (temporal "
                         "ensembling, weights exp(-decay * age)) or fly each chunk to its end")
    ap.add_argument("--decay", type=float, default=0.0,
                    help="with --exec ensemble: weight exp(-decay * age) of a prediction of age steps")
    ap.add_argument("--teammate-obs", action="store_true",
                    help="append the teammate's observation (teams of 2) to each UAV's own")
    ap.add_argument("--teacher", choices=("planner", "replan"), default="planner",
                    help="replan: the planner planning each step afresh (a memoryless teacher)")
    ap.add_argument("--replan-passes", type=int, default=None, metavar="P",
                    help="passes of the local search of --teacher replan at every step "
                         "(default: the config's planner_first_sweeps, 4)")
    ap.add_argument("--fly-teachers", type=int, default=0, metavar="N",
                    help="train nothing: fly both teachers on worlds 1000..1000+N-1 and print f2")
    args = ap.parse_args(argv)
    if args.agreement:
        return agreement()
    if args.fly_teachers:
        return fly_teachers(args.fly_teachers, args.replan_passes)

    import torch
    from gymnasium import spaces

    from csc_env.config import load_config
    from csc_env.core.simulation import Simulation
    from csc_env.envs.observation import N_STATE, N_WINDOW_CHANNELS, ObservationBuilder
    from csc_train.bc.imitation import IGNORED, action_targets
    from csc_train.sb3.vec_env import action_to_unit

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    cfg = load_config("small")
    env = cfg.env.model_copy(update={"obs_window": args.window, "obs_coarse": 8})
    umax = float(cfg.uav.turn_rate_max_rad_s)
    n_act = 5
    space = spaces.Discrete(n_act)  # the 5 turn rates of the shipped clone's head
    dim = ((N_WINDOW_CHANNELS * args.window ** 2 + 64 + N_STATE) * (2 if args.teammate_obs else 1)
           + (n_act if args.prev_action else 0))
    H = max(1, args.chunk)
    net = torch.nn.Sequential(torch.nn.Linear(dim, 128), torch.nn.Tanh(), torch.nn.Linear(128, 128),
                              torch.nn.Tanh(), torch.nn.Linear(128, n_act * H))
    n_steps = cfg.mission.n_steps

    def fly(seeds, student=False, label=True):
        B = len(seeds)
        sim = Simulation(cfg, batch=B, record=False)
        sim.reset(world_seeds=seeds, sensor_seeds=seeds)
        teacher = make_teacher(args.teacher, cfg, args.replan_passes)
        teacher.reset(sim, seed=0)
        builder = ObservationBuilder(sim, env, speed_max=float(cfg.bounds.speed_m_s[1]))
        prev = np.full((B, cfg.n_agents), n_act // 2)
        xs, ys = [], []
        # votes[k] (B, N, n_act): the probabilities predicted for step k so far, weighted
        votes = np.zeros((n_steps + H, B, cfg.n_agents, n_act))
        chunk = None
        while not sim.done:
            k = sim.k
            x = builder.build()
            if args.teammate_obs:  # each UAV also sees its teammate's observation (teams of 2)
                mate = np.empty(cfg.n_agents, dtype=np.int64)
                for members in sim.team_members:
                    m = members[members >= 0]
                    assert len(m) == 2, "--teammate-obs needs teams of 2"
                    mate[m[0]], mate[m[1]] = m[1], m[0]
                x = np.concatenate([x, x[:, mate]], axis=-1)
            if args.prev_action:
                x = np.concatenate([x, np.eye(n_act, dtype=np.float32)[prev]], axis=-1)
            a_t = action_targets(teacher.act(sim) / umax, space) if label else None
            if label and H > 1:  # the planner's own plan for steps k..k+H-1 (IGNORED past t_f)
                y = action_targets(teacher.planned_turn_rates(sim, H) / umax, space)
            if student:
                if H == 1:
                    with torch.no_grad():
                        a = net(torch.as_tensor(x.reshape(-1, dim))).argmax(-1).numpy().reshape(B, -1)
                elif args.execute == "commit":
                    if k % H == 0:
                        with torch.no_grad():
                            chunk = net(torch.as_tensor(x.reshape(-1, dim))).reshape(
                                B, -1, H, n_act).argmax(-1).numpy()
                    a = chunk[:, :, k % H]
                else:
                    with torch.no_grad():
                        prob = torch.softmax(net(torch.as_tensor(x.reshape(-1, dim))).reshape(
                            B, -1, H, n_act), -1).numpy()
                    for j in range(H):  # a prediction made now for step k + j has age j then
                        votes[k + j] += np.exp(-args.decay * j) * prob[:, :, j]
                    a = votes[k].argmax(-1)
            else:
                a = a_t
            if label:
                xs.append(x.reshape(-1, dim))
                ys.append(a_t.ravel() if H == 1 else y.reshape(-1, H))
            sim.step(action_to_unit(a, space).reshape(a.shape) * umax)
            prev = a
        f2 = float(np.mean([sim.metrics(b).f2 for b in range(B)]))
        return (np.concatenate(xs) if xs else None), (np.concatenate(ys) if ys else None), f2

    def fit(X, Y, seed, epochs=8, batch=512):
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        gen = torch.Generator().manual_seed(seed)
        Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y)
        total = 0.0
        for _ in range(epochs):
            total = 0.0
            for idx in torch.randperm(len(Xt), generator=gen).split(batch):
                loss = torch.nn.functional.cross_entropy(net(Xt[idx]).reshape(-1, n_act),
                                                         Yt[idx].reshape(-1), ignore_index=IGNORED)
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
        return total / len(Xt)

    dagger(args, fly, fit, f"teacher {args.teacher} window {args.window} prev-action "
                           f"{args.prev_action} teammate-obs {args.teammate_obs} chunk {H} "
                           f"{args.execute} decay {args.decay}")
    return 0


def dagger(args, fly, fit, label: str) -> None:
    """Round 0 flown by the teacher (``args.episodes`` missions), then ``args.rounds`` rounds
    of ``args.dagger_episodes`` flown by the student, all labelled by the teacher; ``fit`` on all
    data so far after each round, then the student flies the held-out worlds 10000.. (one line
    per round). ``fly(seeds, student, label)`` returns ``(X, Y, f2)``; ``fit(X, Y, seed)`` the
    loss."""
    t0 = time.perf_counter()
    X_all, Y_all, episode = [], [], 0
    evals = list(range(10000, 10000 + args.eval_worlds))
    for r in range(args.rounds + 1):
        n = args.episodes if r == 0 else args.dagger_episodes
        for start in range(0, n, 32):
            seeds = [2 ** 31 + 7919 * args.seed + episode + i for i in range(min(32, n - start))]
            episode += len(seeds)
            X, Y, _ = fly(seeds, student=r > 0)
            X_all.append(X)
            Y_all.append(Y)
        loss = fit(np.concatenate(X_all), np.concatenate(Y_all), seed=args.seed + r)
        _, _, f2 = fly(evals, student=True, label=False)
        print(f"{label}: round {r} loss {loss:.3f} held-out f2 {100 * f2:.1f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)


def make_teacher(kind: str, cfg, passes=None):
    """The team planner of ``cfg``, or (``replan``) the same planner planning every step afresh
    (``PlannerPolicy(replan=True)``, with ``passes`` passes of its search, default the config's
    ``planner_first_sweeps``): its action is a function of the present state alone, where the
    planner's own also depends on the plan it kept."""
    from csc_baselines.planner import PlannerPolicy

    p = PlannerPolicy.from_config(cfg)
    if kind == "planner":
        return p
    return PlannerPolicy(p.n_turns, tuple(int(b) for b in p.blocks), p.sweeps,
                         p.first_sweeps if passes is None else int(passes), p.init_look,
                         p.horizon, p.sweep_every, replan=True)


def fly_teachers(n: int, passes=None) -> int:
    from csc_env.config import load_config
    from csc_env.experiment.missions import run_missions

    cfg = load_config("small")
    seeds = list(range(1000, 1000 + n))
    for kind in ("planner", "replan"):
        t = time.perf_counter()
        res = run_missions(cfg, make_teacher(kind, cfg, passes), segregated=True, world_seeds=seeds,
                           record_paths=False)
        print(f"{kind}: f2 {100 * np.mean([m.f2 for m in res.metrics]):.2f} on worlds "
              f"1000..{999 + n} ({time.perf_counter() - t:.1f} s)", flush=True)
    return 0


def agreement() -> int:
    from gymnasium import spaces

    from csc_baselines import make_policy
    from csc_baselines.planner import PlannerPolicy
    from csc_env.config import load_config
    from csc_env.core.simulation import Simulation
    from csc_env.envs.observation import ObservationBuilder
    from csc_train.bc.imitation import action_targets

    cfg = load_config("small")
    clone = make_policy("ppo:bc_small", cfg)  # the shipped clone of the planner (an SB3Policy)
    seeds = list(range(5000, 5016))
    sim = Simulation(cfg, batch=len(seeds), record=False)
    sim.reset(world_seeds=seeds, sensor_seeds=seeds)
    teacher = PlannerPolicy.from_config(cfg)
    teacher.reset(sim, seed=0)
    builder = ObservationBuilder(sim, cfg.env.model_copy(update=clone.observation), speed_max=clone.speed_max)
    umax = float(cfg.uav.turn_rate_max_rad_s)
    space = spaces.Discrete(5)
    index = lambda u: action_targets(u / umax, space)  # noqa: E731  (the index of each turn rate)
    a_t, a_c = [], []
    while not sim.done:
        obs = builder.build()
        u = teacher.act(sim)
        a_t.append(index(u))
        a_c.append(index(clone.act(sim, obs)))
        sim.step(u)
    a_t, a_c = np.array(a_t), np.array(a_c)
    repeat = a_t[1:] == a_t[:-1]
    agree = a_t[1:] == a_c[1:]
    print(f"planner f2 {100 * np.mean([sim.metrics(b).f2 for b in range(sim.batch)]):.1f} on worlds "
          f"5000..5015; repeats its last action {100 * repeat.mean():.0f} %; the clone agrees "
          f"{100 * (a_t == a_c).mean():.0f} % ({100 * agree[repeat].mean():.0f} % at repeats, "
          f"{100 * agree[~repeat].mean():.0f} % at switches)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
