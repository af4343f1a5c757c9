"""The SimpleSim core: pure JAX functions over explicit state (see :mod:`reload.sim.core`)."""

from reload.sim.core import (
    SimState,
    detect,
    entropy,
    geometry,
    make_state,
    max_available,
    mean_entropy,
    observe,
    reset,
    step,
    step_autoreset,
    true_class_confidence,
)
from reload.sim.params import DEFAULT_CLASS_NAMES, ParamError, SimParams

__all__ = [
    "DEFAULT_CLASS_NAMES", "ParamError", "SimParams", "SimState", "detect", "entropy",
    "geometry", "make_state", "max_available", "mean_entropy", "observe", "reset", "step",
    "step_autoreset", "true_class_confidence",
]
