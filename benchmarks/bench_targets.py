"""Issue 19's speed targets, each measured in one run beside the code path it replaced.

    python benchmarks/bench_targets.py [--quick] [--skip ppo planner ...]

One line per target: the previous code path (run again here, in the same process,
where it is still in the code), the current one, the target, and whether it is
met. Compilation is excluded where the line says "warm" and included where it
says "cold". The load average is printed at the start and the end: on a shared
machine, compare lines of one run only. docs/speed.md has the profile behind
each missed target.

- core: the jitted core at 16384 envs under ``lax.scan`` (its best batch size),
  ``vmap(step_autoreset)`` against ``step_autoreset_batch``; best of 3.
- single: the Gymnasium single env, ``env.step`` with random actions; beside it
  the jitted step alone and one JAX dispatch, the floor of one call per step.
- ppo: ``reload.train.train("ppo", 4M)`` with the packaged config, wall time
  with compilation, evaluations and checkpoints; once with rejax's own
  ``vmap(env.step)`` and once with ``step_batch`` (the same bits).
- handcrafted, planner: ``evaluate(policy, 1000, 0)``, cold and warm.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import bench_sim
import profile_core

TARGETS = ("core", "single", "ppo", "handcrafted", "planner")


def load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def line(name: str, before: str, now: str, target: str, met: bool) -> None:
    print(f"{name:<12} before: {before:<34} now: {now:<34} target: {target:<22} "
          f"{'met' if met else 'MISSED'}", flush=True)


def core(quick: bool) -> None:
    total = 500_000 if quick else 4_000_000
    old = bench_sim.bench_core(16384, total, repeats=3)
    new = bench_sim.bench_core(16384, total, batch_reset=True, repeats=3)
    line("core", f"{old:,.0f} env-steps/s", f"{new:,.0f} env-steps/s", ">= 5,000,000 env-steps/s",
         new >= 5e6)


def single(quick: bool) -> None:
    steps = 2000 if quick else 20000
    rate = bench_sim.bench_single(steps)
    line("single", "(no other code path)", f"{rate:,.0f} steps/s", ">= 50,000 steps/s",
         rate >= 50_000)
    profile_core.single_env(2000 if quick else 5000)


def ppo(quick: bool) -> None:
    import reload.train.rejax_backend as rb
    from reload.train import train

    steps = 262_144 if quick else 4_000_000

    def run():
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = train("ppo", steps, 1, out_dir=d, progress=False)
            return time.perf_counter() - t0, res

    batched = rb.batched_autoreset
    rb.batched_autoreset = lambda cls: cls  # rejax's own vmap(env.step)
    try:
        w0, r0 = run()
    finally:
        rb.batched_autoreset = batched
    w1, r1 = run()

    def fig(w, r):
        return f"{r.steps / w:,.0f}/s ({w:.1f} s, eval {r.best_eval_return:.0f})"

    line("ppo", fig(w0, r0), fig(w1, r1), f"{steps:,} steps in < {30 * steps / 4e6:.0f} s",
         w1 < 30 * steps / 4e6)


def evaluation(policy: str, quick: bool) -> None:
    from reload.evaluate.harness import evaluate

    n = 200 if quick else 1000
    t0 = time.perf_counter()
    evaluate(policy, n, 0)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    evaluate(policy, n, 0)
    warm = time.perf_counter() - t0
    limit = (2.0 if policy == "handcrafted" else 15.0) * n / 1000
    line(policy, "(no other code path)", f"{warm:.1f} s warm, {cold:.1f} s cold",
         f"{n} episodes < {limit:g} s", warm < limit)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller runs (a smoke run)")
    ap.add_argument("--skip", nargs="*", default=[], choices=TARGETS)
    args = ap.parse_args()
    print(f"load at start {load()}", flush=True)
    for t in TARGETS:
        if t in args.skip:
            continue
        if t == "core":
            core(args.quick)
        elif t == "single":
            single(args.quick)
        elif t == "ppo":
            ppo(args.quick)
        else:
            evaluation(t, args.quick)
    print(f"load at end {load()}", flush=True)


if __name__ == "__main__":
    main()
