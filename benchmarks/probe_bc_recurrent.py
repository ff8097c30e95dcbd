"""Probe: does a clone with memory (a GRU over the mission so far) get closer to the team planner?

The planner keeps its plan from step to step; planning every step afresh loses 1.3 of its points
on small (``probe_bc_inputs.py --fly-teachers``), and the next-action clone, a function of the
present observation, stays 2 points under it. A recurrent clone sees the whole mission so far, so
it can carry what it was doing, as the planner's plan does.

The same recipe as ``probe_bc_inputs.py`` (``configs/small.yaml``, the shipped observation: 21 x
21 window, 8 x 8 coarse map, own state; 5 discrete turn rates; ``--episodes`` planner missions,
then ``--rounds`` DAgger rounds of ``--dagger-episodes`` missions flown by the student and
labelled by the planner; the student flies the held-out worlds 10000..10015 after each round;
training worlds ``>= 2**31``), with the network ``Linear(D, 128) - tanh - GRU(128) - Linear(5)``
trained on whole 60-step missions (one sequence per UAV, back-propagation through the mission).
``--no-memory`` zeroes the GRU's state at every step: the same network without memory, the
control.

    python benchmarks/probe_bc_recurrent.py                 # about 10 to 20 minutes on one core
    python benchmarks/probe_bc_recurrent.py --no-memory
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=128)
    ap.add_argument("--dagger-episodes", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--eval-worlds", type=int, default=16)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--batch", type=int, default=64, help="missions' UAV sequences per gradient step")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-memory", action="store_true")
    args = ap.parse_args(argv)

    import torch
    from gymnasium import spaces

    from csc_env.config import load_config
    from csc_env.core.simulation import Simulation
    from csc_env.envs.observation import N_STATE, N_WINDOW_CHANNELS, ObservationBuilder
    from csc_train.bc.imitation import action_targets
    from csc_train.sb3.vec_env import action_to_unit
    from probe_bc_inputs import dagger, make_teacher

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    cfg = load_config("small")
    K = 21
    env = cfg.env.model_copy(update={"obs_window": K, "obs_coarse": 8})
    umax = float(cfg.uav.turn_rate_max_rad_s)
    n_act, hid = 5, args.hidden
    space = spaces.Discrete(n_act)
    dim = N_WINDOW_CHANNELS * K ** 2 + 64 + N_STATE

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.enc = torch.nn.Sequential(torch.nn.Linear(dim, 128), torch.nn.Tanh())
            self.cell = torch.nn.GRUCell(128, hid)
            self.head = torch.nn.Linear(128 + hid, n_act)

        def step(self, x, h):
            e = self.enc(x)
            if args.no_memory:
                h = torch.zeros_like(h)
            h = self.cell(e, h)
            return self.head(torch.cat([e, h], -1)), h

        def forward(self, xs):  # (S, T, dim) -> logits (S, T, n_act)
            h = xs.new_zeros(xs.shape[0], hid)
            out = []
            for t in range(xs.shape[1]):
                o, h = self.step(xs[:, t], h)
                out.append(o)
            return torch.stack(out, 1)

    net = Net()

    def fly(seeds, student=False, label=True):
        B = len(seeds)
        sim = Simulation(cfg, batch=B, record=False)
        sim.reset(world_seeds=seeds, sensor_seeds=seeds)
        teacher = make_teacher("planner", cfg)
        teacher.reset(sim, seed=0)
        builder = ObservationBuilder(sim, env, speed_max=float(cfg.bounds.speed_m_s[1]))
        h = torch.zeros(B * cfg.n_agents, hid)
        xs, ys = [], []
        while not sim.done:
            x = builder.build().reshape(-1, dim)
            a_t = action_targets(teacher.act(sim) / umax, space) if label else None
            if student:
                with torch.no_grad():
                    logits, h = net.step(torch.as_tensor(x), h)
                a = logits.argmax(-1).numpy().reshape(B, -1)
            else:
                a = a_t
            if label:
                xs.append(x.astype(np.float32))
                ys.append(a_t.ravel())
            sim.step(action_to_unit(a, space).reshape(a.shape) * umax)
        f2 = float(np.mean([sim.metrics(b).f2 for b in range(B)]))
        if not label:
            return None, None, f2
        return np.stack(xs, 1), np.stack(ys, 1), f2  # (B * N, T, dim), (B * N, T)

    def fit(X, Y, seed):
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        gen = torch.Generator().manual_seed(seed)
        Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y)
        total = 0.0
        for _ in range(args.epochs):
            total = 0.0
            for idx in torch.randperm(len(Xt), generator=gen).split(args.batch):
                loss = torch.nn.functional.cross_entropy(net(Xt[idx]).reshape(-1, n_act),
                                                         Yt[idx].reshape(-1))
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
                opt.step()
                total += float(loss.detach()) * len(idx)
        return total / len(Xt)

    dagger(args, fly, fit, f"recurrent (memory {not args.no_memory}, hidden {hid}, batch "
                           f"{args.batch}, epochs {args.epochs})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
