"""Training and evaluation of learned policies (stable-baselines3) for csc-env.

* :mod:`train.vec_env`: ``CSCVecEnv``, an SB3 ``VecEnv`` of ``B`` missions stepped as one batch
  in the core, every UAV of every copy one env (parameter sharing).
* :mod:`train.supersuit_env`: the SuperSuit path over the PettingZoo env, with the seeding fix.
* :mod:`train.ppo`: ``csc train`` (runs in ``runs/<name>/``); :mod:`train.config`: its schema.
* :mod:`train.sb3_policy`: ``SB3Policy``, a checkpoint as a :class:`csc_env.policy.Policy`;
  :mod:`train.registry` registers the spec ``ppo:PATH`` (torch loads only when one is built).
* :mod:`train.evaluate`: aliases of ``csc evaluate``'s runner (:mod:`csc_env.experiment`).

See ``docs/rl.md``.
"""
