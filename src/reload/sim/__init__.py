"""The SimpleSim core: pure JAX functions over explicit state (see :mod:`reload.sim.core`),
and its parts by name: observation formats (:mod:`reload.sim.observations`), action
formats (:mod:`reload.sim.actions`), detectors (:mod:`reload.sim.detectors`), world generators
(:mod:`reload.sim.generators`), and the one rollout (:mod:`reload.sim.rollout`)."""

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
    step_autoreset_batch,
    true_class_confidence,
)
from reload.sim.params import DEFAULT_CLASS_NAMES, ParamError, SimParams  # noqa: E402

__all__ = [
    "DEFAULT_CLASS_NAMES", "ParamError", "SimParams", "SimState", "detect", "entropy",
    "geometry", "make_state", "max_available", "mean_entropy", "observe", "reset", "step",
    "step_autoreset", "step_autoreset_batch", "true_class_confidence",
]
