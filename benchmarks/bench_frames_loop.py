"""The frames loop's speed: env-steps/s with detector="frames", batched (issue #29).

    python benchmarks/bench_frames_loop.py [--envs 256] [--steps 50] [--weights PATH]
        [--wide-fov 90]

Steps a batch of environments (vmap over episodes, jit, random twists, a
``lax.scan`` of steps) with the box detector on camera frames (every env-step
renders one frame, runs the CenterNet on it, decodes and associates its boxes),
warm (compilation excluded, and timed apart), and prints env-steps/s, beside the
formula detector's in the same run and the frames and network alone. The
speed does not depend on the weights' values, only on their shapes. One run;
give ``uptime``'s load with its figures (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp

from reload.sim import core, frames
from reload.sim.detectors import register_detector
from reload.sim.frames_detector import FramesDetector
from reload.sim.params import SimParams


def steps_per_s(params: SimParams, envs: int, steps: int) -> tuple[float, float, float]:
    """(env-steps/s, share of the live target slots seen, compile seconds)."""
    keys = jax.random.split(jax.random.PRNGKey(0), envs)
    _, state = jax.vmap(lambda k: core.reset(k, params))(keys)

    @jax.jit
    def run(state, key):
        def body(st, k):
            ks = jax.random.split(k, envs + 1)
            act = jax.random.uniform(ks[0], (envs, 2), minval=-1, maxval=1)
            _, st, _, _, info = jax.vmap(lambda kk, s, a: core.step(kk, s, a, params))(
                ks[1:], st, act)
            live = jax.vmap(lambda s: core.target_mask(s, params))(st)
            return st, (info["in_view"].sum(), live.sum())
        return jax.lax.scan(body, state, jax.random.split(key, steps))

    t0 = time.perf_counter()
    jax.block_until_ready(run(state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, (seen, live) = jax.block_until_ready(run(state, jax.random.PRNGKey(2)))
    rate = envs * steps / (time.perf_counter() - t0)
    return rate, float(seen.sum() / live.sum()), compile_s


def alone_per_s(params: SimParams, n: int, det: FramesDetector) -> tuple[float, float]:
    """(frames/s of render_frame alone, frames/s of the network + decoder alone)."""
    keys = jax.random.split(jax.random.PRNGKey(3), n)
    _, states = jax.vmap(lambda k: core.reset(k, params))(keys)
    render = jax.jit(jax.vmap(lambda k, s: frames.render_frame(k, s, params).rgb))
    net = jax.jit(jax.vmap(lambda x: det.boxes(x, params)))
    rgb = jax.block_until_ready(render(keys, states))
    jax.block_until_ready(net(rgb))
    out = []
    for f, arg in ((render, (keys, states)), (net, (rgb,))):
        t0 = time.perf_counter()
        for _ in range(3):
            jax.block_until_ready(f(*arg))
        out.append(3 * n / (time.perf_counter() - t0))
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--weights", default=None, help="box-detector weights (default: shipped)")
    ap.add_argument("--wide-fov", type=float, default=0.0,
                    help="also time a field of view this wide (degrees); 0: no")
    args = ap.parse_args()
    det = register_detector(FramesDetector(args.weights, name="frames-bench"))
    print(f"load average at start: {os.getloadavg()[0]:.1f}  ({os.cpu_count()} cores)")
    print(f"{'detector':<26} {'env-steps/s':>12} {'seen':>7} {'compile s':>10}")
    rows = [("formula", SimParams()), ("frames", SimParams(detector="frames-bench"))]
    if args.wide_fov:
        rows.append((f"frames, fov {args.wide_fov:g}",
                     SimParams(detector="frames-bench", fov=args.wide_fov)))
    for name, p in rows:
        rate, seen, comp = steps_per_s(p, args.envs, args.steps)
        print(f"{name:<26} {rate:>12,.0f} {seen:>7.1%} {comp:>10.1f}")
    r, n = alone_per_s(SimParams(), args.envs, det)
    print(f"render_frame alone: {r:,.0f} frames/s; network + decoder alone: {n:,.0f} frames/s")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    jnp.zeros(())  # initialise the backend before timing
    main()
