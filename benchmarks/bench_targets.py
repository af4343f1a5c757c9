"""Issue 30's speed targets (numerics 2), each measured in one run beside the code
path it replaced.

    python benchmarks/bench_targets.py [--quick] [--skip ppo planner ...]

One line per target: the previous code path (run again here, in the same process,
where it is still in the code), the current one, the target, and whether it is
met. Compilation is excluded where the line says "warm" and included where it
says "cold". The load average is printed at the start and the end: on a shared
machine, compare lines of one run only. docs/speed.md has the profile behind
each missed target.

- core: the jitted batched core under ``lax.scan`` (``step_autoreset_batch``,
  the Gymnasium VectorEnv's path) at 1,024, 16,384 and 65,536 envs: numerics 1
  (rebuilt by ``numerics1.py``, checked against numerics 1's pins first) against
  numerics 2, with ``prob_sum`` (the VectorEnv) and without (the trainers);
  interleaved, best of 3. The target compares the best batch size of each.
  Actions come from the counter hash, so that the benchmark's own random actions
  cost both sides little.
- single: the Gymnasium single env, ``env.step`` with a fixed action, against one
  JAX dispatch (a jitted identity of the same arguments), the floor of any env
  that makes one call per step, measured in the same run; and the jitted step
  alone.
- ppo: ``reload.train.train("ppo", 4M)`` with the packaged config, wall time
  with compilation, evaluations and checkpoints (not issue 30's target; skip it
  with ``--skip ppo``).
- handcrafted, planner: ``evaluate(policy, 1000, 0)``, cold and warm.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import jax
import jax.numpy as jnp
import numerics1
import numpy as np

from reload.sim import core, stream
from reload.sim.params import SimParams

TARGETS = ("core", "single", "ppo", "handcrafted", "planner")
CORE_SIZES = (1024, 16384, 65536)


def load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def line(name: str, before: str, now: str, target: str, met: bool) -> None:
    print(f"{name:<12} before: {before:<34} now: {now:<34} target: {target:<22} "
          f"{'met' if met else 'MISSED'}", flush=True)


def core_rollout(n: int, length: int, params: SimParams, prob_sum: bool = True, step=None):
    """A jitted rollout of ``length`` steps of ``n`` envs, auto-resetting, with
    actions from the counter hash; ``step(keys, state, actions)`` is
    ``core.step_autoreset_batch`` unless given."""
    if step is None:
        def step(keys, st, acts):
            return core.step_autoreset_batch(keys, st, acts, params, prob_sum=prob_sum)

    def one(carry, t):
        keys, st = carry
        w = stream.hash_words(t.astype(jnp.uint32), jnp.uint32(7),
                              jnp.arange(2 * n, dtype=jnp.uint32))
        acts = stream.bits_to_uniform(w).reshape(n, 2) * 2.0 - 1.0
        keys, _, st, r, _, _ = step(keys, st, acts)
        return (keys, st), r.sum()

    @jax.jit
    def f(keys):
        keys, _, st = jax.vmap(lambda k: core.reset_stream(k, params))(keys)
        _, r = jax.lax.scan(one, (keys, st), jnp.arange(length))
        return r.sum()

    return f


def core_rates(total: int, sizes=CORE_SIZES, repeats: int = 3) -> dict:
    """``{(variant, n): env-steps/s}``, interleaved, best of ``repeats``."""
    p = SimParams()
    fns = {}
    for n in sizes:
        length = max(16, total // n)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(n))
        with numerics1.numerics1():
            fns[("numerics 1", n)] = (core_rollout(n, length, p), keys, length)
            jax.block_until_ready(fns[("numerics 1", n)][0](keys))  # compiled under it
        for name, prob in (("numerics 2", True), ("numerics 2, no prob_sum", False)):
            fns[(name, n)] = (core_rollout(n, length, p, prob), keys, length)
            jax.block_until_ready(fns[(name, n)][0](keys))
    best = dict.fromkeys(fns, 0.0)
    for _ in range(repeats):
        for k, (f, keys, length) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(keys))
            best[k] = max(best[k], k[1] * length / (time.perf_counter() - t0))
    return best


def core_target(quick: bool) -> None:
    print(f"numerics 1 rebuilt: {numerics1.check()}", flush=True)
    rates = core_rates(262_144 if quick else 4_000_000)
    for n in CORE_SIZES:
        r1, r2, r3 = (rates[(v, n)] for v in ("numerics 1", "numerics 2",
                                                "numerics 2, no prob_sum"))
        print(f"core {n:>6} envs: numerics 1 {r1:>11,.0f}  numerics 2 {r2:>11,.0f} "
              f"(x{r2 / r1:.2f})  without prob_sum {r3:>11,.0f} (x{r3 / r1:.2f}) env-steps/s",
              flush=True)
    best1 = max(rates[("numerics 1", n)] for n in CORE_SIZES)
    best2 = max(rates[("numerics 2", n)] for n in CORE_SIZES)
    line("core", f"{best1:,.0f} env-steps/s", f"{best2:,.0f} (x{best2 / best1:.2f})",
         ">= x2.5 at best sizes", best2 >= 2.5 * best1)


def single(quick: bool) -> None:
    import gymnasium as gym

    import reload  # noqa: F401  (registers the ids)

    steps = 2000 if quick else 20000
    env = gym.make("reload/SimpleSim-v0")
    env.reset(seed=0)
    raw = env.unwrapped
    a = np.array([0.3, 0.1], np.float32)
    ident = jax.jit(lambda c, x: (c, x))

    def env_step():
        if env.step(a)[3]:
            env.reset()

    def jit_step():
        raw._carry, res = raw._step_fn(raw._carry, a)
        np.asarray(res)

    def dispatch():
        np.asarray(ident(raw._carry, a)[1])

    fns = {"env.step": env_step, "jitted step": jit_step, "one dispatch": dispatch}
    best = dict.fromkeys(fns, 1e9)
    for f in fns.values():
        f()
    for _ in range(3):  # interleaved, so that a change of load hits each
        for k, f in fns.items():
            t0 = time.perf_counter()
            for _ in range(steps // 3):
                f()
            best[k] = min(best[k], (time.perf_counter() - t0) / (steps // 3) * 1e6)
    print("single env: " + ", ".join(f"{k} {v:.1f} us" for k, v in best.items()), flush=True)
    ratio = best["env.step"] / best["one dispatch"]
    line("single", f"floor {best['one dispatch']:.1f} us",
         f"{1e6 / best['env.step']:,.0f} steps/s (x{ratio:.2f})", "<= x1.3 the floor",
         ratio <= 1.3)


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
            core_target(args.quick)
        elif t == "single":
            single(args.quick)
        elif t == "ppo":
            ppo(args.quick)
        else:
            evaluation(t, args.quick)
    print(f"load at end {load()}", flush=True)


if __name__ == "__main__":
    main()
