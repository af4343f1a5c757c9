"""The learned detector's cost: env-steps/s with detector=learned against the
formula, in one run (issue #15).

    python benchmarks/bench_detector.py [--envs 64] [--steps 200] [--wide-fov 120]

Steps a batch of environments (vmap over episodes, jit, random twists) with each
detector, warm (compilation excluded, and timed apart), and prints steps/s and
the share of target slots in view:

- ``formula``: the thesis's formula;
- ``learned``: the fast path (only the slots in view rendered and classified,
  ``LearnedDetector(fast=True)``, the default);
- ``learned-reference``: every slot rendered and classified by the flax
  ``Classifier`` (``fast=False``), the path the fast one is tested against;
- the two learned paths again with a wide field of view (``--wide-fov``
  degrees), where many more slots are in view;
- the camera alone (renders/s).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from reload.sim import camera, core
from reload.sim.detectors import register_detector
from reload.sim.learned import LearnedDetector
from reload.sim.params import SimParams


def steps_per_s(params: SimParams, envs: int, steps: int) -> tuple[float, float, float]:
    """(env-steps/s, share of the slots of live targets in view, compile seconds)."""
    keys = jax.random.split(jax.random.PRNGKey(0), envs)
    _, state = jax.vmap(lambda k: core.reset(k, params))(keys)

    @jax.jit
    def run(state, key):
        def body(carry, k):
            st = carry
            ks = jax.random.split(k, envs + 1)
            act = jax.random.uniform(ks[0], (envs, 2), minval=-1, maxval=1)
            _, st, r, _, info = jax.vmap(lambda kk, s, a: core.step(kk, s, a, params))(
                ks[1:], st, act)
            live = jax.vmap(lambda s: core.target_mask(s, params))(st)
            return st, (info["in_view"].sum(), live.sum())
        return jax.lax.scan(body, state, jax.random.split(key, steps))

    t0 = time.perf_counter()
    jax.block_until_ready(run(state, jax.random.PRNGKey(1)))  # compile
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, (seen, live) = jax.block_until_ready(run(state, jax.random.PRNGKey(2)))
    rate = envs * steps / (time.perf_counter() - t0)
    return rate, float(seen.sum() / live.sum()), compile_s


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
    ap.add_argument("--wide-fov", type=float, default=120.0,
                    help="field of view (degrees) of the many-in-view rows; 0 skips them")
    args = ap.parse_args()
    register_detector(LearnedDetector(name="learned-reference", fast=False))
    rows = [("formula", SimParams()),
            ("learned", SimParams(detector="learned")),
            ("learned-reference", SimParams(detector="learned-reference"))]
    if args.wide_fov:
        rows += [(f"learned, fov={args.wide_fov:g}",
                  SimParams(detector="learned", fov=args.wide_fov)),
                 (f"learned-reference, fov={args.wide_fov:g}",
                  SimParams(detector="learned-reference", fov=args.wide_fov))]
    res = {}
    for name, p in rows:
        res[name] = steps_per_s(p, args.envs, args.steps)
        rate, share, comp = res[name]
        print(f"{name}: {rate:,.0f} env-steps/s  ({100 * share:.1f}% of slots in view, "
              f"compiled in {comp:.1f} s)", flush=True)
    formula = res["formula"][0]
    for name, _ in rows[1:]:
        print(f"{name}: {formula / res[name][0]:.1f}x slower than the formula")
    ref = res["learned-reference"][0]
    print(f"learned fast path: {res['learned'][0] / ref:.1f}x the reference")
    if args.wide_fov:
        a, b = rows[3][0], rows[4][0]
        print(f"with fov={args.wide_fov:g}: {res[a][0] / res[b][0]:.1f}x the reference")
    rend = renders_per_s(args.envs * 5 * 20)
    print(f"camera alone: {rend:,.0f} renders/s; 5 renders a step would cap a step at "
          f"{rend / 5:,.0f} env-steps/s")


if __name__ == "__main__":
    main()
