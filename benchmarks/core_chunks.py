"""The batched core with each step's batch split into chunks (issue 30's idea of
keeping a chunk of envs in cache), against the unsplit step, in one run.

    python benchmarks/core_chunks.py [--steps 2e6] [--chunks 256 1024 4096]

The rollout is ``bench_targets.core_rollout`` (``step_autoreset_batch`` under
``lax.scan``, actions from the counter hash), with the step's envs split into
chunks run one after another by ``lax.map`` (each chunk resets its own ended envs,
at most a 16th of the chunk, as a batch of that size does). With and without
``prob_sum``; at 1,024, 16,384 and 65,536 envs; interleaved, best of 3;
env-steps/s. Not in the library: docs/speed.md has what it measured.
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
from bench_targets import core_rollout

from reload.sim import core
from reload.sim.params import SimParams


def chunked_step(n: int, chunk: int | None, params: SimParams, prob_sum: bool):
    """``step_autoreset_batch`` over ``n`` envs in chunks of ``chunk``; None (the
    rollout's own unsplit step) for no chunks."""
    if chunk is None or chunk >= n:
        return None

    def step(keys, st, acts):
        def split(a):
            return a.reshape((n // chunk, chunk) + a.shape[1:])

        out = jax.lax.map(lambda x: core.step_autoreset_batch(*x, params, prob_sum=prob_sum),
                          jax.tree.map(split, (keys, st, acts)))
        return jax.tree.map(lambda a: a.reshape((n,) + a.shape[2:]), out)

    return step


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=float, default=2e6, help="env-steps per measurement")
    ap.add_argument("--chunks", type=int, nargs="+", default=[256, 1024, 4096])
    args = ap.parse_args()
    print("load at start " + "/".join(f"{x:.2f}" for x in os.getloadavg()), flush=True)
    p, fns = SimParams(), {}
    for n in (1024, 16384, 65536):
        length = max(16, int(args.steps) // n)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(n))
        for prob in (True, False):
            for chunk in [None] + [c for c in args.chunks if c < n]:
                f = core_rollout(n, length, p, prob, step=chunked_step(n, chunk, p, prob))
                jax.block_until_ready(f(keys))
                fns[(n, prob, chunk)] = (f, keys, length)
    best = dict.fromkeys(fns, 0.0)
    for _ in range(3):
        for k, (f, keys, length) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(keys))
            best[k] = max(best[k], k[0] * length / (time.perf_counter() - t0))
    for (n, prob, chunk), v in best.items():
        print(f"{n:>6} envs  prob_sum {'yes' if prob else 'no ':<3}  chunk {chunk or 'none':>5}: "
              f"{v:>11,.0f} env-steps/s")
    print("load at end " + "/".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
