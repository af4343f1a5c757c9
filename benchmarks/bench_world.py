"""The cost per env-step of each world option against the plain world, in one run
(issue #14; docs/scenarios.md).

    python benchmarks/bench_world.py [--envs N] [--steps N] [--repeats K] [--quick]

Each variant runs the same jitted core rollout (``make_rollout`` of bench_sim.py:
``vmap`` over N envs, ``lax.scan``, random twists, auto-reset). Every round times the
plain world and then each variant right after it, so each ratio compares two calls
made a fraction of a second apart; on a shared machine whose load comes and goes this
is what keeps the ratio honest. Printed: the best time of each variant, and the
median (and quartiles) over the rounds of its ratio to the plain call just before.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sim import make_rollout  # noqa: E402

from reload.sim import scenarios  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402

VARIANTS = {
    "plain": SimParams(),
    "solid_targets": SimParams(solid_targets=True),
    "known_targets=false": SimParams(known_targets=False),
    "solid + unknown": SimParams(solid_targets=True, known_targets=False),
    "2 walls": SimParams(num_walls=2),
    "2 walls + solid + unknown": SimParams(num_walls=2, solid_targets=True, known_targets=False),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=400, help="scan length per round")
    ap.add_argument("--repeats", type=int, default=15, help="rounds")
    ap.add_argument("--quick", action="store_true", help="a smoke run")
    args = ap.parse_args()
    if args.quick:
        args.envs, args.steps, args.repeats = 64, 64, 2
    variants = dict(VARIANTS)
    variants["scenario cluttered-room (6 walls)"] = scenarios.scenario_params("cluttered-room")
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(args.envs))
    fns = {}
    for name, p in variants.items():
        fns[name] = make_rollout(args.envs, args.steps, p)
        fns[name](keys).block_until_ready()  # compile
    def timed(fn) -> float:
        t0 = time.perf_counter()
        fn(keys).block_until_ready()
        return time.perf_counter() - t0

    best = {name: float("inf") for name in fns}
    ratios: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(args.repeats):
        for name, fn in fns.items():
            t_plain = timed(fns["plain"])
            t = t_plain if name == "plain" else timed(fn)
            best["plain"] = min(best["plain"], t_plain)
            best[name] = min(best[name], t)
            ratios[name].append(t / t_plain)
    n = args.envs * args.steps
    print(f"devices: {jax.devices()}  jax {jax.__version__}  {args.envs} envs x {args.steps} "
          f"steps, {args.repeats} rounds")
    print(f"{'variant':36s} {'best ns/step':>12s} {'env-steps/s':>12s} {'x plain (median)':>17s} "
          f"{'quartiles':>12s}")
    for name, t in best.items():
        q1, med, q3 = np.percentile(ratios[name], [25, 50, 75])
        print(f"{name:36s} {1e9 * t / n:12.1f} {n / t:12,.0f} {med:17.2f} "
              f"{q1:6.2f}-{q3:.2f}")


if __name__ == "__main__":
    main()
