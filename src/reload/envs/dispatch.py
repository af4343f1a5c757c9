"""The single env's choice of JAX dispatch: small jitted calls run inline on the
calling thread, unless the user chose otherwise.

On CPU, running a small jitted call inline cuts the latency of one SimpleSim step
from about 100 us to about 35 us (the single Gymnasium env makes one call per
step; benchmarks/bench_sim.py). JAX reads its ``jax_cpu_enable_async_dispatch``
setting once, when it starts its CPU backend, and for the whole process; so
:class:`reload.envs.SimpleSimEnv` calls :func:`prefer_inline_dispatch` when it is
built (nothing else in reload touches the setting, and ``import reload`` changes
no JAX setting). It takes effect only if JAX has not yet run anything in the
process; call it yourself first thing to be sure. The environment variable
``JAX_CPU_ENABLE_ASYNC_DISPATCH`` (JAX's own), when set, wins: ``=1`` keeps JAX's
default everywhere.
"""

from __future__ import annotations

import os

import jax


def prefer_inline_dispatch() -> bool:
    """Set ``jax_cpu_enable_async_dispatch`` to False unless the environment variable
    ``JAX_CPU_ENABLE_ASYNC_DISPATCH`` says otherwise; returns whether it did."""
    if "JAX_CPU_ENABLE_ASYNC_DISPATCH" in os.environ:
        return False
    jax.config.update("jax_cpu_enable_async_dispatch", False)
    return True
