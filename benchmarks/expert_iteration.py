"""Expert iteration, one round: does training the network on the search's actions
lift the network alone?

    python benchmarks/expert_iteration.py [--episodes 384] [--steps 3000] [--out FILE]

1. Runs :class:`reload.policies.search.OptionSearchPolicy` over the shipped
   ``pretrained`` network on ``--episodes`` episodes of seed 1 (not the
   evaluation's seed 0) and keeps every live step's observation and action.
2. Trains the network's mean action toward the search's actions (squared error,
   Adam, minibatches of 1024) from the shipped weights, the critic and the
   log-std left as they are.
3. Evaluates the network alone before and after on the 1000 harness episodes of
   seed 0 and prints % of max available, by M, and the paired difference.

``--out FILE`` writes the trained network as a checkpoint. Figures, not
assertions; docs/training.md has the run.
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

import reload  # noqa: F401
from reload.evaluate.harness import evaluate
from reload.evaluate.metrics import paired_comparison, summarize
from reload.policies import get_policy, networks
from reload.policies.search import OptionSearchPolicy
from reload.sim import core
from reload.sim.params import SimParams
from reload.sim.rollout import episode_keys, step_alive


def collect(search: OptionSearchPolicy, params: SimParams, seed: int, episodes: int):
    """(obs, action) of every live step of the search's episodes."""

    def episode(env_k, pol_k):
        key, obs, state = core.reset_stream(env_k, params)

        def body(c, t):
            key, obs, state, carry = c
            alive = state.budget > 0
            action, carry = search.act(jax.random.fold_in(pol_k, t), obs, carry, state, params)
            key, nobs, state, _, _, _ = step_alive(key, obs, state, action, params)
            return (key, nobs, state, carry), (obs, action, alive)

        init = (key, obs, state, search.init(params))
        return jax.lax.scan(body, init, jnp.arange(params.max_budget))[1]

    run = jax.jit(jax.vmap(episode))
    env_k, pol_k = episode_keys(seed, 0, episodes)
    out = []
    for i in range(0, episodes, search.max_batch):
        o, a, alive = jax.device_get(run(env_k[i:i + search.max_batch],
                                         pol_k[i:i + search.max_batch]))
        out.append((o[alive], a[alive]))
        print(f"  collected {min(i + search.max_batch, episodes)}/{episodes} episodes",
              flush=True)
    return np.concatenate([o for o, _ in out]), np.concatenate([a for _, a in out])


def distil(pol, params: SimParams, obs: np.ndarray, act: np.ndarray, steps: int, lr: float,
           seed: int):
    """The network's weights after ``steps`` of Adam on the mean action's squared error."""

    def loss(net, o, a):
        mu = jax.vmap(lambda x: networks.apply(pol.module, net, networks.initial_carry(
            pol.network), x, params)[1])(o)
        return jnp.mean(jnp.sum((mu - a) ** 2, axis=-1))

    opt = optax.adam(lr)

    @jax.jit
    def update(net, state, key):
        idx = jax.random.randint(key, (1024,), 0, obs.shape[0])
        value, grads = jax.value_and_grad(loss)(net, jnp.asarray(obs)[idx], jnp.asarray(act)[idx])
        updates, state = opt.update(grads, state, net)
        return optax.apply_updates(net, updates), state, value

    net, state = pol.net, opt.init(pol.net)
    key = jax.random.PRNGKey(seed)
    for i in range(steps):
        key, k = jax.random.split(key)
        net, state, value = update(net, state, k)
        if i % max(1, steps // 5) == 0 or i == steps - 1:
            print(f"  step {i + 1}/{steps}: loss {float(value):.4f}", flush=True)
    return net


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=384)
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    base = get_policy("pretrained")
    search = OptionSearchPolicy(base, args.samples)
    params = search.params_override(SimParams())
    t0 = time.perf_counter()
    obs, act = collect(search, params, 1, args.episodes)
    t1 = time.perf_counter()
    print(f"search: {len(obs)} steps of {args.episodes} episodes (seed 1) in {t1 - t0:.0f} s")
    net = distil(base, params, obs, act, args.steps, args.lr, 0)
    print(f"distilled in {time.perf_counter() - t1:.0f} s")
    student = copy.copy(base)
    student.net, student.name = net, "pretrained+expert-iteration"
    before, after = evaluate(base, 1000, 0), evaluate(student, 1000, 0)
    for r in (before, after):
        s = summarize(r)
        by_m = " / ".join(f"{v['pct_max']:.1f}" for v in s["by_num_targets"].values())
        print(f"{r.policy:>28}: {s['pct_max']:.2f}% of max (CI {s['pct_max_ci95'][0]:.2f}.."
              f"{s['pct_max_ci95'][1]:.2f}); M=1..5 {by_m}")
    c = paired_comparison(after, before)
    print(f"paired, after - before: {c['mean_difference']:+.1f} per episode "
          f"[{c['ci95'][0]:+.1f}, {c['ci95'][1]:+.1f}], Wilcoxon p = {c['wilcoxon_p']:.2g}")
    if args.out:
        from reload.ckpt import save_policy

        save_policy(args.out, jax.device_get(net), dict(base.meta, expert_iteration=vars(args)))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
