"""First-person camera frames per second (issue #29; target >= 5,000 frames/s at 64 x 64).

    python benchmarks/bench_frames.py [--batches 64,256,1024] [--size 64] [--walls 3]
                                      [--repeats 5]

Renders batches of frames (:func:`reload.sim.frames.render_frame` under ``jit`` and
``vmap``) of random worlds (``reset``, 5 targets, ``--walls`` walls), warm
(compilation timed apart), and prints frames/s per batch size: the best of
``--repeats`` timed calls, each rendering the same batch with fresh keys. It prints
the machine's load (``os.getloadavg``) before and after, since on a shared machine
the figures are only comparable within one run.
"""

from __future__ import annotations

import argparse
import os
import time

import jax

from reload.sim import core, frames
from reload.sim.params import SimParams


def frames_per_s(params: SimParams, batch: int, repeats: int) -> tuple[float, float]:
    """(frames/s, compile seconds) at one batch size."""
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    _, state = jax.vmap(lambda k: core.reset(k, params))(keys)
    render = jax.jit(jax.vmap(lambda k, s: frames.render_frame(k, s, params)))
    t0 = time.perf_counter()
    jax.block_until_ready(render(keys, state))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for r in range(repeats):
        ks = jax.random.split(jax.random.PRNGKey(r + 1), batch)
        jax.block_until_ready(ks)
        t0 = time.perf_counter()
        jax.block_until_ready(render(ks, state))
        best = min(best, time.perf_counter() - t0)
    return batch / best, compile_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", default="64,256,1024")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--walls", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    params = SimParams(frame_size=a.size, num_walls=a.walls)
    print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cpus); {jax.devices()[0].platform}")
    print(f"frames {a.size} x {a.size}, {params.max_targets} targets, {a.walls} walls")
    for b in (int(x) for x in a.batches.split(",")):
        rate, comp = frames_per_s(params, b, a.repeats)
        print(f"batch {b:5d}: {rate:9.0f} frames/s   (compile {comp:.1f} s)")
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
