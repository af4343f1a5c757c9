"""SimpleSim speed: env-steps per second of each front end (issue #2).

    python benchmarks/bench_sim.py [--steps N] [--quick]
    python benchmarks/bench_sim.py --walls [--quick]  # what walls and the rays/map formats cost
    python benchmarks/bench_sim.py --map [--quick]    # map image vs vector observation

(a) the Gymnasium single env (gymnasium.make, random actions),
(b) the Gymnasium VectorEnv with 256 envs,
(c) the jitted core under vmap, whole rollouts under lax.scan, at 1, 256, 4096
    and 16384 envs: vmap(step_autoreset), and step_autoreset_batch (which resets
    only the envs whose episode ended; same bits) beside it.
Targets on the 2-core reference machine: (a) >= 20,000 steps/s, (c) >= 1,000,000
env-steps/s at the best batch size. Compilation is excluded (a warm-up call); (c) is
the best of 3 calls. docs/speed.md has the profile behind these figures.

``--walls`` measures instead what walls and the range-reading observations cost
(issue 14): the jitted core at 4096 envs under lax.scan, for the plain world
and for 2 and 4 walls, in the relative, relative+counts+rays and
relative+counts+map observations, each against the plain world in the same run
(best of 3 repeats each, interleaved). With ``--quick``, 1M env-steps per call
instead of 4M.

``--map`` instead compares, in one run, the jitted core's env-steps/s with the
vector observations (relative, relative+counts) and the map images (map,
map+counts: a 32 x 32 image rendered every step), with and without 4 walls, at
64 and 1024 envs (64 is ppo-cnn's batch); every observation is summed so that
none of the rendering is optimised away. The ratios are what to compare.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

import reload  # noqa: F401  (registers the ids)
from reload.sim import core
from reload.sim.params import SimParams


def bench_single(steps: int) -> float:
    env = gym.make("reload/SimpleSim-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    for a in actions[:500]:  # warm-up (compilation)
        if env.step(a)[3]:
            env.reset()
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def bench_vector(num_envs: int, steps: int) -> float:
    env = gym.make_vec("reload/SimpleSim-v0", num_envs=num_envs,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32))
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32))
    return steps * num_envs / (time.perf_counter() - t0)


def make_rollout(num_envs: int, length: int, params: SimParams, batch_reset: bool = False):
    """A jitted rollout of ``length`` steps of ``num_envs`` envs with random
    actions, auto-resetting (the shape of an on-policy training loop): with
    ``vmap(core.step_autoreset)``, or with ``batch_reset`` with
    ``core.step_autoreset_batch`` (the same bits; resets only the ended envs)."""

    def one_step(carry, _):
        keys, state, k_act = carry
        k_act, k = jax.random.split(k_act)
        acts = jax.random.uniform(k, (num_envs, 2), minval=-1, maxval=1)
        if batch_reset:
            keys, obs, state, reward, done, _ = core.step_autoreset_batch(
                keys, state, acts, params)
        else:
            keys, obs, state, reward, done, _ = jax.vmap(
                lambda k, s, a: core.step_autoreset(k, s, a, params))(keys, state, acts)
        return (keys, state, k_act), reward.sum()

    @jax.jit
    def rollout(keys):
        keys, _, state = jax.vmap(lambda k: core.reset_stream(k, params))(keys)
        carry = (keys, state, jax.random.PRNGKey(1))
        _, rewards = jax.lax.scan(one_step, carry, None, length=length)
        return rewards.sum()

    return rollout


def make_obs_rollout(num_envs: int, length: int, params: SimParams):
    """As :func:`make_rollout`, but every observation is consumed (summed), so a
    benchmark of the observation cannot be optimised away."""

    def one_step(carry, _):
        keys, state, k_act, acc = carry
        k_act, k = jax.random.split(k_act)
        acts = jax.random.uniform(k, (num_envs, 2), minval=-1, maxval=1)
        keys, obs, state, reward, done, _ = jax.vmap(
            lambda k, s, a: core.step_autoreset(k, s, a, params))(keys, state, acts)
        return (keys, state, k_act, acc + obs.sum() + reward.sum()), None

    @jax.jit
    def rollout(keys):
        keys, obs, state = jax.vmap(lambda k: core.reset_stream(k, params))(keys)
        carry = (keys, state, jax.random.PRNGKey(1), obs.sum())
        (_, _, _, acc), _ = jax.lax.scan(one_step, carry, None, length=length)
        return acc

    return rollout


def bench_observations(quick: bool) -> None:
    """env-steps/s of each observation format, in one run (``--map``)."""
    total = 32_768 if quick else 262_144
    for walls in (0, 4):
        for n in (64, 1024):
            rates = {}
            for obs in ("relative", "relative+counts", "map", "map+counts"):
                params = SimParams(observation=obs, num_walls=walls)
                fn = make_obs_rollout(n, max(16, total // n), params)
                keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(n))
                fn(keys).block_until_ready()
                t0 = time.perf_counter()
                fn(keys).block_until_ready()
                rates[obs] = n * max(16, total // n) / (time.perf_counter() - t0)
            base = rates["relative"]
            for obs, r in rates.items():
                print(f"walls {walls}  {n:>5} envs  {obs:<16} {r:>12,.0f} env-steps/s"
                      f"  ({r / base:.3f} x relative)", flush=True)


def bench_core(num_envs: int, total_steps: int, params: SimParams | None = None,
               batch_reset: bool = False, repeats: int = 1) -> float:
    params = params or SimParams()
    length = max(16, total_steps // num_envs)
    fn = make_rollout(num_envs, length, params, batch_reset)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(num_envs))
    fn(keys).block_until_ready()
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(keys).block_until_ready()
        best = max(best, num_envs * length / (time.perf_counter() - t0))
    return best


WALL_CASES = (("plain world (relative)", {}),
              ("2 walls", {"num_walls": 2}),
              ("4 walls", {"num_walls": 4}),
              ("rays format, no walls", {"observation": "relative+counts+rays"}),
              ("rays format, 4 walls", {"observation": "relative+counts+rays", "num_walls": 4}),
              ("map format, 4 walls", {"observation": "relative+counts+map", "num_walls": 4}))


def bench_walls(total_steps: int, num_envs: int = 4096, repeats: int = 3) -> None:
    """Env-steps/s of each case of ``WALL_CASES`` and its cost per env-step against the
    plain world, measured in one run (compilation excluded, best of ``repeats``)."""
    length = max(16, total_steps // num_envs)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(num_envs))
    fns = []
    for _, kw in WALL_CASES:
        fn = make_rollout(num_envs, length, SimParams(**kw))
        fn(keys).block_until_ready()  # compile
        fns.append(fn)
    best = [0.0] * len(fns)
    for _ in range(repeats):  # interleaved, so that a change of load hits every case
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn(keys).block_until_ready()
            best[i] = max(best[i], num_envs * length / (time.perf_counter() - t0))
    base = best[0]
    print(f"walls and rays: jitted core, vmap x {num_envs} under lax.scan, "
          f"{num_envs * length:,} env-steps per call, best of {repeats}")
    for (name, _), rate in zip(WALL_CASES, best, strict=True):
        print(f"  {name:<26} {rate:>12,.0f} env-steps/s  {1e9 / rate:>7.1f} ns/env-step  "
              f"x{base / rate:.2f} the plain world's cost")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps of the single env")
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    ap.add_argument("--walls", action="store_true",
                    help="the cost of walls (0/2/4) and of the rays/map formats instead")
    ap.add_argument("--map", action="store_true", help="map image vs vector observations")
    args = ap.parse_args()
    if args.map:
        print(f"devices: {jax.devices()}  jax {jax.__version__}")
        bench_observations(args.quick)
        return
    steps = 2000 if args.quick else args.steps
    total = 200_000 if args.quick else 4_000_000
    print(f"devices: {jax.devices()}  jax {jax.__version__}")
    if args.walls:
        bench_walls(1_000_000 if args.quick else total)
        return
    print(f"(a) Gymnasium single env, random actions: {bench_single(steps):>12,.0f} steps/s")
    print(f"(b) Gymnasium VectorEnv, 256 envs:       "
          f"{bench_vector(256, 20 if args.quick else 200):>12,.0f} env-steps/s")
    best = 0.0
    for n in (1, 256, 4096, 16384):
        tot = min(total, 20_000) if n == 1 else total
        r = bench_core(n, tot, repeats=3)
        rb = bench_core(n, tot, batch_reset=True, repeats=3)
        best = max(best, r, rb)
        print(f"(c) jitted core, vmap x {n:>5} under lax.scan: {r:>12,.0f} env-steps/s; "
              f"resetting only ended envs (step_autoreset_batch): {rb:>12,.0f} "
              f"(x{rb / r:.2f})")
    print(f"best core throughput: {best:,.0f} env-steps/s")


if __name__ == "__main__":
    main()
