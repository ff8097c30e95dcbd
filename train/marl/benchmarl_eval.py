"""The held-out learning curve of a BenchMARL run: a BenchMARL ``Callback``.

At the end of each of BenchMARL's evaluations (``Experiment._evaluation_loop``: after the first
iteration and every ``experiment.evaluation_interval`` frames) :class:`HeldOutEvaluation` flies
the experiment's current policy, as :class:`csc_train.marl.policy.BenchMARLPolicy` (the live
module, deterministic actions), through the mission runner (:func:`csc_env.experiment.runner.fly`) on
fixed held-out world seeds (sensor seeds ``cfg.sensor_seed + w``, policy seed 0: what
``csc evaluate --first-world W0 --worlds n`` flies) with the run's env config, and rewrites
``<experiment folder>/evaluations.csv`` atomically, one row per evaluation (:data:`EVAL_COLUMNS`):

* ``frames``: BenchMARL's ``total_frames`` (env steps of all copies collected so far);
* ``agent_steps``: ``frames`` times the UAVs of the group;
* ``wall_time_s``: seconds since the experiment was set up, without the time of these held-out
  evaluations (BenchMARL's own evaluation episodes are included);
* ``eval_f2_mean`` / ``eval_f2_sd`` (ddof 1) and the same for ``detected_sighting``;
* ``eval_time_s``: the time of this evaluation.

The same checkpoint gives the same numbers: the policy is deterministic and the worlds fixed.
"""

from __future__ import annotations

import time
from typing import List, Sequence

import numpy as np

from csc_env.extras import require

require("marl", what="BenchMARL held-out evaluation")

from benchmarl.experiment.callback import Callback  # noqa: E402

from csc_env.config import load_config
from csc_env.experiment.runner import csv_text, fly
from csc_env.runs.files import write_text
from csc_train.marl.policy import BenchMARLPolicy

__all__ = ["HeldOutEvaluation", "EVAL_COLUMNS", "EVAL_FILE"]

#: columns of a BenchMARL run's evaluations.csv
EVAL_COLUMNS = ("iteration", "frames", "agent_steps", "wall_time_s", "eval_f2_mean", "eval_f2_sd",
                "eval_detections_mean", "eval_detections_sd", "eval_worlds", "eval_time_s")
EVAL_FILE = "evaluations.csv"


def _sd(x: np.ndarray) -> float:
    return float(x.std(ddof=1)) if len(x) > 1 else 0.0


class HeldOutEvaluation(Callback):
    """Fly the live policy on ``world_seeds`` at each BenchMARL evaluation (module docstring).

    Args:
        world_seeds: held-out world seeds (below ``2**31``).
    """

    def __init__(self, world_seeds: Sequence[int]):
        super().__init__()
        self.world_seeds = [int(w) for w in world_seeds]
        self._reset()

    def _reset(self) -> None:
        self.rows: List[dict] = []
        self._t0 = None
        self._eval_time = 0.0

    def __getstate__(self):
        # BenchMARL pickles its callbacks into config.pkl: keep the settings only, not the
        # experiment (set on the callback before the pickle) or a run's rows and clock
        return {"world_seeds": list(self.world_seeds)}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.experiment = None
        self._reset()

    def on_setup(self):
        self._t0 = time.perf_counter()

    def evaluate(self) -> dict:
        """Mean and sd of f2 and sightings of the experiment's current policy on the worlds."""


        exp = self.experiment
        # the run's env config; the policy builds its own observations and turn rates
        cfg = load_config(exp.task.config["env"])
        pol = BenchMARLPolicy.from_experiment(exp)
        rows = fly(cfg, pol, self.world_seeds)
        f2 = np.array([r["f2"] for r in rows])
        det = np.array([r["detected_sighting"] for r in rows], dtype=float)
        return {"eval_f2_mean": float(f2.mean()), "eval_f2_sd": _sd(f2),
                "eval_detections_mean": float(det.mean()), "eval_detections_sd": _sd(det)}

    def on_evaluation_end(self, rollouts):
        exp = self.experiment
        if self._t0 is None:
            self._t0 = time.perf_counter()
        start = time.perf_counter()
        ev = self.evaluate()
        took = time.perf_counter() - start
        wall = start - self._t0 - self._eval_time
        self._eval_time += took
        frames = int(exp.total_frames)
        self.rows.append({"iteration": int(exp.n_iters_performed) + 1, "frames": frames,
                          "agent_steps": frames * len(exp.group_map["uav"]),
                          "wall_time_s": round(wall, 3), **ev,
                          "eval_worlds": len(self.world_seeds), "eval_time_s": round(took, 3)})
        write_text(exp.folder_name / EVAL_FILE, csv_text(self.rows, EVAL_COLUMNS))
