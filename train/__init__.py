"""Learned policies for csc-env: training (``csc train``) and the policy specs of checkpoints.

One subpackage per back end: :mod:`csc_train.sb3` (PPO with parameter sharing),
:mod:`csc_train.bc` (behaviour cloning + DAgger), :mod:`csc_train.marl` (TorchRL / BenchMARL),
:mod:`csc_train.rllib` (RLlib's PPO on Ray).

* :mod:`csc_train.sb3.vec_env`: ``CSCVecEnv``, an SB3 ``VecEnv`` of ``B`` missions stepped as one batch
  in the core, every UAV of every copy one env (parameter sharing).
* :mod:`csc_train.sb3.supersuit_env`: the SuperSuit path over the PettingZoo env, with the seeding fix.
* :mod:`csc_train.sb3.ppo`: ``csc train`` (runs in ``runs/<name>/``); :mod:`csc_train.config`: its schema.
* :mod:`csc_train.sb3.policy`: ``SB3Policy``, a checkpoint as a :class:`csc_env.policy.Policy`;
  :mod:`csc_train.registry` registers the spec ``ppo:PATH`` (torch loads only when one is built).

See ``docs/rl.md``.
"""
