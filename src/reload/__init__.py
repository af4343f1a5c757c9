"""reload: reinforcement-learning-based active object detection (the ReLOaD thesis's
SimpleSim, its baselines, training and evaluation, and more)."""

from reload import envs  # noqa: F401  (registers the Gymnasium ids)
from reload.sim import SimParams, SimState, reset, step  # noqa: F401

__version__ = "0.3.0"
