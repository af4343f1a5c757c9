"""The simulator's JAX core, batched with ``vmap`` and rolled out under ``lax.scan``
inside one ``jit``: thousands of episodes per call, no Python in the loop.

    python examples/jax_vmap.py                     # 4096 episodes
    python examples/jax_vmap.py --envs 8            # a smoke test (CI)
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from reload.sim import SimParams, reset, step


def rollout_returns(key: jax.Array, num_envs: int, params: SimParams) -> jax.Array:
    """Returns of ``num_envs`` episodes of uniform random twists, each run for the
    whole ``max_budget`` (an episode is done after its own budget B; the steps
    after that are masked out)."""
    k_reset, k_run = jax.random.split(key)
    obs, state = jax.vmap(lambda k: reset(k, params))(jax.random.split(k_reset, num_envs))
    batched_step = jax.vmap(lambda k, s, a: step(k, s, a, params))

    def body(carry, k):
        state, total, done = carry
        k_act, k_env = jax.random.split(k)
        action = jax.random.uniform(k_act, (num_envs, 2), minval=-1.0, maxval=1.0)
        _, state, reward, now_done, _ = batched_step(jax.random.split(k_env, num_envs),
                                                     state, action)
        total = total + jnp.where(done, 0.0, reward)
        return (state, total, done | now_done), None

    init = (state, jnp.zeros(num_envs), jnp.zeros(num_envs, bool))
    (_, total, _), _ = jax.lax.scan(body, init, jax.random.split(k_run, params.max_budget))
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=4096, help="episodes in one batch")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    params = SimParams()  # every constant of the simulator, validated
    run = jax.jit(rollout_returns, static_argnums=(1, 2))
    key = jax.random.PRNGKey(args.seed)
    t0 = time.perf_counter()
    returns = jax.block_until_ready(run(key, args.envs, params))  # compiles, then runs
    t1 = time.perf_counter()
    returns = jax.block_until_ready(run(jax.random.fold_in(key, 1), args.envs, params))
    t2 = time.perf_counter()
    steps = args.envs * params.max_budget
    print(f"{args.envs} random-policy episodes: mean return {float(returns.mean()):.1f} "
          f"(min {float(returns.min()):.1f}, max {float(returns.max()):.1f})")
    print(f"first call (with compilation) {t1 - t0:.2f} s; second call {t2 - t1:.3f} s, "
          f"{steps / (t2 - t1):,.0f} env-steps/s")


if __name__ == "__main__":
    main()
