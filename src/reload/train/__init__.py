"""Training SAC, PPO and DQN on SimpleSim (rejax under jit, or stable-baselines3).

    from reload.train import train
    res = train("ppo", timesteps=4_000_000, seeds=3, out_dir="runs/ppo")
    policy = load_policy(res.best_checkpoint)      # a jittable reload Policy

See docs/training.md.
"""

from reload.ckpt import CheckpointError
from reload.policies.trained import load_policy, pretrained_policy
from reload.train.config import ConfigError, load_config
from reload.train.run import TrainResult
from reload.train.trainer import train

__all__ = ["CheckpointError", "ConfigError", "TrainResult", "load_config", "load_policy",
           "pretrained_policy", "train"]
