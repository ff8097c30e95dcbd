"""Training and evaluation of learned policies (stable-baselines3) for csc-env."""
