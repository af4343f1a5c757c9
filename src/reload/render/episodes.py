"""Episodes run for pictures: the videos' recorded steps and fig. 4.3's example.

Both run the one rollout (:mod:`reload.sim.rollout`) with the harness's episode
keys, so what is drawn is the episode ``reload evaluate`` scores under the same
seed and index.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import numpy as np

from reload.sim.params import SimParams
from reload.sim.rollout import episode_key, rollout, rollout_callable


@functools.lru_cache(maxsize=8)
def _episode_fn(policy, params: SimParams):
    """A jitted ``(env_key, policy_key) -> Rollout`` recording every step of a
    jittable policy (cached per policy and params)."""

    def act(key, obs, carry, state):
        return policy.act(key, obs, carry, state, params)

    return jax.jit(lambda ek, pk: rollout(ek, pk, act, policy.init(params), params, "steps"))


def episode_steps(policy, params: SimParams, seed: int, episode: int) -> tuple[Any, dict]:
    """``(first state, steps)`` of episode ``episode`` of seed ``seed``, recording every
    step's state, reward and info, as NumPy. For a jittable policy ``steps`` has
    one entry per step of ``max_budget`` (those past the episode's budget repeat
    its end); for a NumPy policy, one per step taken."""
    env_key, pol_key = episode_key(seed, episode)
    if policy.jittable:
        r = jax.device_get(_episode_fn(policy, params)(env_key, pol_key))
        return r.first, r.steps
    out = rollout_callable(env_key[None], lambda obs, t: policy.act_batch(obs), params, "steps")
    first = jax.tree.map(lambda x: x[0], out["first"])
    return first, jax.tree.map(lambda x: x[0], out["steps"])


def confidence_example(params: SimParams | None = None, seed: int = 0,
                       policy: str = "handcrafted", min_targets: int = 3) -> dict:
    """Run episodes ``0, 1, ...`` of ``policy`` under seed ``seed`` until one has at least
    ``min_targets`` targets (trying up to 50) and return its per-target mean
    confidence per class (``prob_sum / obs_count``), true classes and counts."""
    from reload.policies import get_policy

    p = params or SimParams()
    pol = get_policy(policy)
    p = pol.params_override(p)
    for e in range(50):
        env_key, pol_key = episode_key(seed, e)
        st = jax.device_get(_final_fn(pol, p)(env_key, pol_key))
        if int(st.num_targets) >= min(min_targets, p.max_targets):
            break
    m = int(st.num_targets)
    count = np.asarray(st.obs_count)[:m]
    prob = np.asarray(st.prob_sum)[:m]
    mean = np.where(count[:, None] > 0, prob / np.maximum(count, 1)[:, None], np.nan)
    return {"mean_confidence": mean, "true_class": np.asarray(st.target_class)[:m],
            "obs_count": count, "episode": e, "policy": pol.name}


@functools.lru_cache(maxsize=4)
def _final_fn(policy, params: SimParams):
    """A jitted ``(env_key, policy_key) -> final state`` of one episode."""

    def act(key, obs, carry, state):
        return policy.act(key, obs, carry, state, params)

    return jax.jit(lambda ek, pk: rollout(ek, pk, act, policy.init(params), params).final)
