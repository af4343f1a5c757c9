"""reload: reinforcement-learning-based active object detection (the ReLOaD thesis's
SimpleSim, its baselines, training and evaluation, and more).

``import reload`` registers the Gymnasium ids and imports nothing heavy: JAX and the
simulator load on first use of ``reload.SimParams``, ``reload.reset``, ... or of a
submodule, so ``reload --help`` answers at once."""

import importlib

from reload import envs  # noqa: F401  (registers the Gymnasium ids; imports no JAX)

__version__ = "0.3.0"

# names of the simulator exported here, imported on first use (PEP 562)
_LAZY = {"SimParams": "reload.sim", "SimState": "reload.sim", "reset": "reload.sim",
         "step": "reload.sim"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'reload' has no attribute {name!r}")
