"""Training SAC, PPO and DQN on SimpleSim (rejax under jit, or stable-baselines3).

    from reload.train import train
    res = train("ppo", timesteps=4_000_000, seeds=3, out_dir="runs/ppo")
    policy = load_policy(res.best_checkpoint)      # a jittable reload Policy

See docs/training.md.
"""

import importlib

# imported on first use (PEP 562), so that the command line's ``reload --help``
# loads no JAX
_LAZY = {"CheckpointError": "reload.ckpt", "load_policy": "reload.policies.trained",
         "pretrained_policy": "reload.policies.trained", "ConfigError": "reload.train.config",
         "load_config": "reload.train.config", "TrainResult": "reload.train.run",
         "train": "reload.train.trainer"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'reload.train' has no attribute {name!r}")


__all__ = ["CheckpointError", "ConfigError", "TrainResult", "load_config", "load_policy",
           "pretrained_policy", "train"]
