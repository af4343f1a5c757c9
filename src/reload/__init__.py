"""reload: reinforcement-learning-based active object detection (the ReLOaD thesis's
SimpleSim, its baselines, training and evaluation, and more)."""

import os

import jax

# Run small jitted calls inline on the calling thread. On CPU this cuts the
# latency of one SimpleSim step from about 100 us to about 35 us (the single
# Gymnasium env makes one call per step; see benchmarks/bench_sim.py). It only
# takes effect if set before JAX starts its CPU backend; set the environment
# variable JAX_CPU_ENABLE_ASYNC_DISPATCH=1 to keep JAX's default.
if "JAX_CPU_ENABLE_ASYNC_DISPATCH" not in os.environ:
    jax.config.update("jax_cpu_enable_async_dispatch", False)

from reload import envs  # noqa: F401  (registers the Gymnasium ids)
from reload.sim import SimParams, SimState, reset, step  # noqa: F401

__version__ = "0.3.0"
