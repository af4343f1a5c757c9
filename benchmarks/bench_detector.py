"""The learned detector's cost: env-steps/s with detector=learned against the
formula, in one run (issue #15).

    python benchmarks/bench_detector.py [--envs 64] [--steps 200]

Steps a batch of environments (vmap over episodes, jit, random twists) with each
detector, warm (compilation excluded), and prints steps/s and their ratio, and
the share of a learned step spent rendering the camera images.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from reload.sim import camera, core
from reload.sim.params import SimParams


def steps_per_s(params: SimParams, envs: int, steps: int) -> float:
    keys = jax.random.split(jax.random.PRNGKey(0), envs)
    _, state = jax.vmap(lambda k: core.reset(k, params))(keys)

    @jax.jit
    def run(state, key):
        def body(carry, k):
            st = carry
            ks = jax.random.split(k, envs + 1)
            act = jax.random.uniform(ks[0], (envs, 2), minval=-1, maxval=1)
            _, st, r, _, _ = jax.vmap(lambda kk, s, a: core.step(kk, s, a, params))(
                ks[1:], st, act)
            return st, r.sum()
        return jax.lax.scan(body, state, jax.random.split(key, steps))

    jax.block_until_ready(run(state, jax.random.PRNGKey(1)))  # compile
    t0 = time.perf_counter()
    jax.block_until_ready(run(state, jax.random.PRNGKey(2)))
    return envs * steps / (time.perf_counter() - t0)


def renders_per_s(n: int) -> float:
    f = jax.jit(jax.vmap(camera.render))
    u = jnp.full((n, camera.DRAWS_PER_IMAGE), 0.5)
    c = jnp.zeros((n,), jnp.int32)
    d = jnp.full((n,), 100.0)
    jax.block_until_ready(f(u, c, d, d))
    t0 = time.perf_counter()
    jax.block_until_ready(f(u, c, d, d))
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    formula = steps_per_s(SimParams(), args.envs, args.steps)
    learned = steps_per_s(SimParams(detector="learned"), args.envs, args.steps)
    rend = renders_per_s(args.envs * 5 * 20)
    print(f"formula: {formula:,.0f} env-steps/s")
    print(f"learned: {learned:,.0f} env-steps/s  ({formula / learned:.1f}x slower)")
    print(f"camera alone: {rend:,.0f} renders/s; 5 renders a step would cap a step at "
          f"{rend / 5:,.0f} env-steps/s, so rendering is "
          f"{100 * learned / (rend / 5):.0f}% of a learned step")


if __name__ == "__main__":
    main()
