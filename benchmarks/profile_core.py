"""Where a SimpleSim step's time goes (issue 19): a kernel profile of the batched
core, the compiled program's shape, the single env's costs, and experiments.

    python benchmarks/profile_core.py [--envs 16384] [--quick]

(1) **Kernel profile.** One jitted rollout of the batched core (``vmap`` of
    ``core.step_autoreset`` under ``lax.scan``, as ``bench_sim.py`` (c)) is run
    under ``jax.profiler.trace``; the time of every XLA kernel (fusion, copy,
    loop) is summed and each kernel is put in the part of the step its ops come
    from. The core labels its parts with ``jax.named_scope`` (random_bits,
    reset, move, detect, entropy, observe, autoreset_select); kernels without a
    label are "other" (reward, state updates, the loop).
(2) **The compiled step**: kernels per step, and the ``while`` loops in it
    (JAX lowers threefry on the CPU as a rolled loop of 5 iterations).
(3) **The single Gymnasium env**: the time of one ``env.step`` beside that of
    the jitted step alone, and of a jitted identity of the same arguments (what
    one JAX dispatch costs here, the floor of any one-call-per-step env).
(4) **Experiments**, each against the baseline in one run (best of 5,
    interleaved), with whether it gives the same bits: resetting only the ended
    envs (``core.step_autoreset_batch``, adopted), threefry written out round
    by round (the same random bits as ``jax.random.bits``, and here the same
    results, but not adopted: inside the trainers' programs the detector's
    floats compiled to other last bits; docs/speed.md), and two that change the
    numbers and so are not adopted (docs/speed.md says why): entropy as
    ``p * log(p)`` with a safe log, and a cheap counter hash instead of
    threefry.

Figures, not assertions; docs/speed.md has the measured ones and the load.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core
from reload.sim.params import SimParams

PARTS = ("random_bits", "reset", "move", "detect", "entropy", "observe", "autoreset_select")


def rollout_fn(n: int, length: int, p: SimParams, batch_reset: bool = False):
    """A jitted rollout of ``length`` steps of ``n`` envs, random actions."""

    def one(carry, _):
        keys, st, ka = carry
        ka, k = jax.random.split(ka)
        acts = jax.random.uniform(k, (n, 2), minval=-1, maxval=1)
        if batch_reset:
            keys, o, st, r, _, _ = core.step_autoreset_batch(keys, st, acts, p)
        else:
            keys, o, st, r, _, _ = jax.vmap(
                lambda kk, s, a: core.step_autoreset(kk, s, a, p))(keys, st, acts)
        return (keys, st, ka), (r, o.sum())

    @jax.jit
    def f(keys):
        keys, _, st = jax.vmap(lambda kk: core.reset_stream(kk, p))(keys)
        _, out = jax.lax.scan(one, (keys, st, jax.random.PRNGKey(1)), None, length=length)
        return out

    return f


def part_of(op_name: str) -> str:
    # a scope shows as "/detect/" in op names, or as "vmap(detect)" under vmap;
    # the outermost scope wins (the observation inside a reset is the reset's)
    found = [(m.start(), part) for part in PARTS
             for m in re.finditer(rf"[(/]{part}[)/]", op_name + "/")]
    if found:
        return min(found)[1]
    if "jit(_uniform)" in op_name:
        return "benchmark's actions"
    return "other"


def kernel_profile(n: int, length: int) -> None:
    p = SimParams()
    f = rollout_fn(n, length, p)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(n))
    jax.block_until_ready(f(keys))
    hlo = f.lower(keys).compile().as_text()
    # kernel name -> (output shape, op_name of its root)
    meta = {}
    for m in re.finditer(r"^\s*%?([\w.\-]+) = (\S+(?: \S+)*?) (fusion|copy|while)\((.*)$", hlo,
                         re.M):
        op = re.search(r'op_name="([^"]*)"', m.group(0))
        meta[m.group(1)] = (m.group(2)[:40], op.group(1) if op else "")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with jax.profiler.trace(d, create_perfetto_trace=True):
            jax.block_until_ready(f(keys))
        wall = time.perf_counter() - t0
        events = json.load(gzip.open(next(Path(d).rglob("*.trace.json.gz"))))
    events = events["traceEvents"] if isinstance(events, dict) else events
    dur = collections.Counter()
    for e in events:
        if e.get("ph") == "X" and e["name"] in meta:
            dur[e["name"]] += e["dur"] * 1e-6
    # copies and loops carry no op_name: a u32 loop carry belongs to the random bits
    by_part = collections.Counter()
    for name, t in dur.items():
        shape, op = meta[name]
        part = part_of(op)
        if part == "other" and shape.startswith(("u32", "(s32[], u32")):
            part = "random_bits"
        by_part[part] += t
    total = sum(dur.values())
    print(f"(1) kernel profile: vmap x {n} under lax.scan, {length} steps, "
          f"{n * length / wall:,.0f} env-steps/s under the profiler")
    print(f"    kernel time {total:.3f} s in all ({1e9 * total / (n * length):.0f} ns of "
          "kernel time per env-step, over the machine's threads)")
    for part, t in by_part.most_common():
        print(f"    {part:<18} {100 * t / total:5.1f}%  {1e9 * t / (n * length):6.0f} ns/env-step")
    print("    top kernels:")
    for name, t in dur.most_common(12):
        shape, op = meta[name]
        print(f"      {100 * t / total:5.1f}%  {name:<30} {shape:<22} {op[-60:]}")
    fusions = len(re.findall(r"= \S+ fusion\(", hlo))
    loops = len(re.findall(r"= \(.*\) while\(", hlo))
    print(f"(2) compiled rollout: {fusions} fusion kernels, {loops} while loops "
          "(the scan, and threefry's rolled rounds in each of reset and step)")


def single_env(steps: int) -> None:
    import gymnasium as gym

    import reload  # noqa: F401  (registers the ids)

    env = gym.make("reload/SimpleSim-v0")
    env.reset(seed=0)
    raw = env.unwrapped
    a = np.array([0.3, 0.1], np.float32)

    def timed(fn) -> float:
        fn()
        best = 1e9
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(steps):
                fn()
            best = min(best, (time.perf_counter() - t0) / steps)
        return best * 1e6

    def env_step():
        if env.step(a)[3]:
            env.reset()

    def jit_step():
        raw._carry, res = raw._step_fn(raw._carry, a)
        np.asarray(res)

    ident = jax.jit(lambda c, x: (c, x))

    def jit_identity():
        _, res = ident(raw._carry, a)
        np.asarray(res)

    t_env, t_jit, t_id = timed(env_step), timed(jit_step), timed(jit_identity)
    print(f"(3) single env: env.step {t_env:.1f} us ({1e6 / t_env:,.0f} steps/s); the jitted "
          f"step alone {t_jit:.1f} us; a jitted identity of the same arguments {t_id:.1f} us "
          f"(one JAX dispatch). Ceiling of one call per step: {1e6 / t_jit:,.0f} steps/s")


def _entropy_safe_log(p, num_classes):
    return -jnp.sum(p * jnp.log(jnp.where(p > 0, p, 1.0)), axis=-1) / jnp.log(float(num_classes))


def _hash_draws(key, n, with_key):
    # murmur3's 32-bit finaliser over (key, counter): an experiment only (a
    # different stream), to see what a cheaper generator than threefry would give
    def fmix(h):
        h = h ^ (h >> 16)
        h = h * jnp.uint32(0x85EBCA6B)
        h = h ^ (h >> 13)
        h = h * jnp.uint32(0xC2B2AE35)
        return h ^ (h >> 16)

    extra = 2 if with_key else 0
    c = jnp.arange(n + extra, dtype=jnp.uint32)
    bits = fmix(fmix(c * jnp.uint32(0x9E3779B9) ^ key[0]) + key[1])
    return (bits[:2] if with_key else None), core.bits_to_uniform(bits[extra:])


_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def threefry_bits(key, n):
    """``jax.random.bits(key, (n,), jnp.uint32)`` for a raw key (JAX's default
    partitionable threefry-2x32 of the counters 0..n-1), written out as integer
    arithmetic: the same bits (:func:`experiments` checks them against JAX's
    first), without the rolled loop that JAX lowers threefry to on the CPU."""
    u = jnp.uint32
    k0, k1 = key[0], key[1]
    ks = (k0, k1, k0 ^ k1 ^ u(0x1BD11BDA))
    x0 = jnp.zeros((n,), u) + ks[0]  # the counters' high words are 0
    x1 = jnp.arange(n, dtype=u) + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = ((x1 << u(r)) | (x1 >> u(32 - r))) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + u(i + 1)
    return x0 ^ x1


def _written_out_draws(key, n, with_key):
    extra = 2 if with_key else 0
    bits = threefry_bits(key, n + extra)
    return (bits[:2] if with_key else None), core.bits_to_uniform(bits[extra:])


def experiments(n: int, length: int) -> None:
    p = SimParams()
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(n))
    for m in (1, 27, 59):
        want = jax.vmap(lambda k, m=m: jax.random.bits(k, (m,), jnp.uint32))(keys)
        if not np.array_equal(np.asarray(jax.vmap(lambda k, m=m: threefry_bits(k, m))(keys)),
                              np.asarray(want)):
            raise AssertionError(f"threefry_bits gives other bits than jax.random.bits ({m})")
    variants = {
        "baseline (vmap of step_autoreset)": ({}, False),
        "reset only ended envs (step_autoreset_batch)": ({}, True),
        "threefry written out (the same random bits)": ({"_uniform_draws": _written_out_draws},
                                                        False),
        "entropy with a safe log": ({"entropy": _entropy_safe_log}, False),
        "counter hash instead of threefry": ({"_uniform_draws": _hash_draws}, False),
        "all three": ({"entropy": _entropy_safe_log, "_uniform_draws": _hash_draws}, True),
    }
    saved = {k: getattr(core, k) for k in ("entropy", "_uniform_draws")}
    fns, outs = {}, {}
    for name, (patch, batch_reset) in variants.items():
        try:
            for k, v in patch.items():
                setattr(core, k, v)  # read at trace time, so the patch is baked in here
            fns[name] = rollout_fn(n, length, p, batch_reset)
            outs[name] = jax.block_until_ready(fns[name](keys))
        finally:
            for k, v in saved.items():
                setattr(core, k, v)
    best = dict.fromkeys(fns, 1e9)
    for _ in range(5):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(keys))
            best[name] = min(best[name], time.perf_counter() - t0)
    ref = outs["baseline (vmap of step_autoreset)"]
    base = best["baseline (vmap of step_autoreset)"]
    print(f"(4) experiments, vmap x {n}, {length} steps, best of 5 interleaved:")
    for name in fns:
        same = all(np.array_equal(np.asarray(x), np.asarray(y))
                   for x, y in zip(outs[name], ref, strict=True))
        print(f"    {name:<46} {n * length / best[name]:>11,.0f} env-steps/s  "
              f"x{base / best[name]:.2f}  same bits: {'yes' if same else 'no'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=16384)
    ap.add_argument("--quick", action="store_true", help="smaller runs (a smoke test)")
    args = ap.parse_args()
    n = 1024 if args.quick else args.envs
    length = 16 if args.quick else max(16, 2_000_000 // n)
    print(f"devices: {jax.devices()}  jax {jax.__version__}")
    kernel_profile(n, 16)
    single_env(200 if args.quick else 4000)
    experiments(n, length)


if __name__ == "__main__":
    main()
