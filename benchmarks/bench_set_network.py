"""ppo-set's training throughput with the set network's attention as it is
(``reload.policies.networks.QueryKey``, the value projection after the pooling)
against the form it replaced (both projections per slot), interleaved in one run.

    python benchmarks/bench_set_network.py [--repeats 3]

Both networks have the same parameters; the old one is rebuilt here as the
"before" column. Prints env-steps/s of whole training chunks (the packaged config,
compile excluded, best of ``--repeats``) and the ratio; docs/training.md ("Time to
quality") has the measured figures and their load.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import flax.linen as nn
import jax
import jax.numpy as jnp

from reload.policies import networks
from reload.sim.params import SimParams
from reload.train.config import EnvConfig, load_config
from reload.train.ppo_set import SetPPO


class PerSlotSetActorCritic(networks.SetActorCritic):
    """The set network before issue 30: keys and values projected for every slot."""

    @nn.compact
    def __call__(self, h, glob, slots, mask):
        act = networks.ACTIVATIONS[self.activation]
        x = act(nn.Dense(self.hidden, name="slot_0")(slots))
        x = act(nn.Dense(self.hidden, name="slot_1")(x))
        g = act(nn.Dense(self.hidden, name="global")(glob))
        m = mask[..., None]
        count = jnp.maximum(jnp.sum(mask, axis=-1, keepdims=True), 1.0)
        mean = jnp.sum(x * m, axis=-2) / count
        mx = jnp.max(jnp.where(m > 0, x, -1e9), axis=-2)
        mx = jnp.where(jnp.sum(mask, axis=-1, keepdims=True) > 0, mx, 0.0)
        q = nn.Dense(self.hidden, name="query")(g)
        score = jnp.sum(nn.Dense(self.hidden, name="key")(x) * q[..., None, :], axis=-1)
        score = jnp.where(mask > 0, score / math.sqrt(self.hidden), -1e9)
        w = jax.nn.softmax(score, axis=-1) * mask
        att = jnp.sum(w[..., None] * nn.Dense(self.hidden, name="value_proj")(x), axis=-2)
        z = act(nn.Dense(self.hidden, name="trunk")(jnp.concatenate([g, mean, mx, att], -1)))
        mu, log_std, value = networks.heads(self, z, act)
        return h, mu, log_std, value


def runner(cls):
    current = networks.SetActorCritic
    networks.SetActorCritic = cls  # network_from_config builds the module by this name
    try:
        cfg = load_config("ppo-set")
        r = SetPPO("ppo-set", cfg, EnvConfig.from_config(cfg),
                   SimParams(observation="relative+counts"), 10_000_000)
        ts = r.init_state([0])
        jax.block_until_ready(r.chunk(ts).params)  # compiled
    finally:
        networks.SetActorCritic = current
    return r, ts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print("load at start " + "/".join(f"{x:.2f}" for x in os.getloadavg()), flush=True)
    runs = {"per slot (before)": runner(PerSlotSetActorCritic),
            "QueryKey (now)": runner(networks.SetActorCritic)}
    best = dict.fromkeys(runs, 0.0)
    for _ in range(a.repeats):
        for name, (r, ts) in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(r.chunk(ts).params)
            best[name] = max(best[name], r.chunk_steps / (time.perf_counter() - t0))
    for name, rate in best.items():
        print(f"{name:<18} {rate:>9,.0f} env-steps/s")
    before, now = best.values()
    print(f"ratio now / before: x{now / before:.2f}")
    print("load at end " + "/".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
