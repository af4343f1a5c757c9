"""The SimpleSim core: pure JAX functions over explicit state (see :mod:`reload.sim.core`),
and its parts by name: observation formats (:mod:`reload.sim.observations`), action
formats (:mod:`reload.sim.actions`), detectors (:mod:`reload.sim.detectors`), world generators
(:mod:`reload.sim.generators`), and the one rollout (:mod:`reload.sim.rollout`)."""

import os

import jax

# Run small jitted calls inline on the calling thread. On CPU this cuts the
# latency of one SimpleSim step from about 100 us to about 35 us (the single
# Gymnasium env makes one call per step; see benchmarks/bench_sim.py). It only
# takes effect if set before JAX starts its CPU backend; set the environment
# variable JAX_CPU_ENABLE_ASYNC_DISPATCH=1 to keep JAX's default. (It is set here,
# where the simulator is first imported, not in ``import reload``, which imports
# no JAX so that ``reload --help`` answers at once.)
if "JAX_CPU_ENABLE_ASYNC_DISPATCH" not in os.environ:
    jax.config.update("jax_cpu_enable_async_dispatch", False)

from reload.sim.core import (  # noqa: E402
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
