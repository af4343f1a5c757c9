"""The evaluation harness: run any policy on a fixed, seeded set of episodes.

Episodes are keyed and run by the one rollout (:mod:`reload.sim.rollout`):
episode ``e`` of a run with seed ``s`` is drawn from ``fold_in(PRNGKey(s), e)``,
so every policy evaluated with the same seed sees the same worlds, budgets and
target counts, and the same detector noise wherever its actions agree with
another's. Episodes run batched: ``vmap`` over episodes, ``lax.scan`` over
``max_budget`` steps, one ``jit`` per policy and params (kept across calls for
the built-in policies, :meth:`Policy.cache_key`). For a policy whose episodes do
not depend on their batch (``Policy.lane_independent``: the built-in rules and
planners) the full batches take the episodes longest budget first and each
stops when its last episode ends (:func:`episode_order`); every episode's
outcome is the same as in seed order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from reload.policies import Policy, get_policy
from reload.policies.base import CallablePolicy
from reload.sim import core
from reload.sim.actions import ActionError, action_format
from reload.sim.params import SimParams
from reload.sim.rollout import episode_keys, episode_outcome, rollout, rollout_callable


class PolicyError(RuntimeError):
    """A policy produced an invalid action during evaluation."""


@dataclasses.dataclass
class EpisodeResults:
    """Per-episode results of one policy (arrays of length ``num_episodes``)."""

    policy: str
    seed: int
    params: SimParams
    episode: np.ndarray  # (E,) episode index within the run (its seed is fold_in(seed, e))
    num_targets: np.ndarray  # (E,) M
    budget: np.ndarray  # (E,) B
    episode_return: np.ndarray  # (E,)
    max_available: np.ndarray  # (E,)
    obs_count: np.ndarray  # (E, T) steps each target was in view (= its observations)
    final_entropy: np.ndarray  # (E, T) Hbar_m at the end (0 in unused slots)
    paths: np.ndarray | None = None  # (K, max_budget + 1, 3) x, y, heading of the first K
    targets: np.ndarray | None = None  # (K, T, 4) x, y, facing, class of the first K

    @property
    def num_episodes(self) -> int:
        return len(self.episode)


def _check_action_shape(policy: Policy, params: SimParams) -> None:
    obs_s = jax.ShapeDtypeStruct((params.obs_size,), jnp.float32)
    state_s = jax.eval_shape(lambda k: core.reset(k, params)[1], jax.random.PRNGKey(0))
    carry_s = jax.eval_shape(lambda: policy.init(params))
    out = jax.eval_shape(lambda k, o, c, s: policy.act(k, o, c, s, params)[0],
                         jax.random.PRNGKey(0), obs_s, carry_s, state_s)
    want = action_format(params).shape
    if out.shape != want:
        raise PolicyError(
            f"policy {policy.name!r} returned actions of shape {out.shape} at step 1; "
            f"the {params.action} action format needs shape {want}"
        )


def make_batch_rollout(policy: Policy, params: SimParams, record_paths: bool) -> Callable:
    """A jitted function ``(env_keys, policy_keys) -> per-episode outputs``: the one
    rollout (:func:`reload.sim.rollout.rollout`) under ``vmap``."""

    def act(key, obs, carry, state):
        return policy.act(key, obs, carry, state, params)

    def one_episode(env_key, pol_key):
        r = rollout(env_key, pol_key, act, policy.init(params), params,
                    "pose" if record_paths else None, until_done=policy.lane_independent)
        out = episode_outcome(r.first, r.final, params)
        out["bad_step"] = r.bad_step
        if record_paths:
            out["paths"] = r.poses
        else:
            del out["targets"]
        return out

    return jax.jit(jax.vmap(one_episode))


# compiled batch rollouts of policies with a cache key (Policy.cache_key), kept
# across evaluate() calls: a second evaluation of the same policy compiles nothing
_ROLLOUTS: dict[Any, Callable] = {}


def _compiled_rollout(policy: Policy, params: SimParams, record_paths: bool) -> Callable:
    key = policy.cache_key()
    key = None if key is None else (key, params, record_paths)
    if key is not None and key in _ROLLOUTS:
        return _ROLLOUTS[key]
    _check_action_shape(policy, params)
    fn = make_batch_rollout(policy, params, record_paths)
    if key is not None:
        if len(_ROLLOUTS) >= 16:  # the oldest goes (dicts keep insertion order)
            del _ROLLOUTS[next(iter(_ROLLOUTS))]
        _ROLLOUTS[key] = fn
    return fn


def _run_callable(policy: CallablePolicy, params: SimParams, env_k: jax.Array,
                  record_paths: bool) -> dict[str, np.ndarray]:
    """A batch of episodes of a NumPy policy (:func:`reload.sim.rollout.rollout_callable`),
    its actions checked by the action format."""
    fmt = action_format(params)
    n = env_k.shape[0]

    def act_batch(obs, t):
        try:
            return fmt.validate(policy.act_batch(obs), params, batch=n,
                                where=f"policy {policy.name!r} at step {t + 1}")
        except ActionError as e:
            raise PolicyError(str(e)) from None

    out = rollout_callable(env_k, act_batch, params, "pose" if record_paths else None)
    out["bad_step"] = np.full(n, -1)
    if record_paths:
        out["paths"] = out.pop("poses")
    else:
        del out["targets"]
    return out


BATCH_SIZE = 250  # episodes per vmapped batch, everywhere by default


def episode_order(params: SimParams, env_keys: jax.Array, batch_size: int, sort: bool
                  ) -> np.ndarray:
    """The order in which the episodes run, ``batch_size`` at a time.

    A batch runs until its longest episode ends, so with ``sort`` the episodes
    of the full batches run longest budget first (a batch then holds episodes of
    similar budgets, and the batches of short ones end early); the last, partial
    batch keeps its episodes, so that every episode runs in a batch of the width
    it would have had. Only for a policy whose episodes do not depend on their
    batch (``Policy.lane_independent``). Otherwise the episodes' own order."""
    n = env_keys.shape[0]
    order = np.arange(n)
    full = (n // batch_size) * batch_size
    if sort and full > batch_size:
        budget = np.asarray(_initial_budgets(params)(env_keys[:full]))
        order[:full] = np.argsort(-budget, kind="stable")
    return order


_BUDGETS: dict[SimParams, Callable] = {}


def _initial_budgets(params: SimParams) -> Callable:
    if params not in _BUDGETS:
        _BUDGETS[params] = jax.jit(jax.vmap(lambda k: core.reset_stream(k, params)[2].budget))
    return _BUDGETS[params]


def evaluate(
    policy: str | Policy | Callable[..., Any],
    num_episodes: int = 1000,
    seed: int = 0,
    params: SimParams | None = None,
    *,
    batch_size: int = BATCH_SIZE,
    record_paths: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> EpisodeResults:
    """Evaluate ``policy`` on ``num_episodes`` seeded episodes.

    Episodes run ``batch_size`` at a time under ``vmap`` (at most the policy's
    :attr:`~reload.policies.base.Policy.max_batch`). Keep the default
    (also the CLI's and ``reload reproduce``'s) to compare figures exactly: XLA
    vectorises a batch of another width differently, and the last bits of
    floating point that differ can steer a long episode of a learned policy
    elsewhere (a few tenths of a return point in the mean of 1000 episodes).

    ``record_paths=K`` keeps the robot's poses and the targets of the first K
    episodes (for path figures). ``progress(done, total)`` is called after each
    batch. Raises :class:`PolicyError` naming the policy and the step when it
    returns a malformed, NaN or infinite action.
    """
    params = params or SimParams()
    pol = get_policy(policy)
    if not isinstance(num_episodes, int) or num_episodes < 1:
        raise ValueError(f"num_episodes={num_episodes!r}: must be an integer >= 1")
    params = pol.params_override(params)
    batch_size = min(batch_size, pol.max_batch or batch_size)
    if pol.jittable:
        fn = _compiled_rollout(pol, params, record_paths > 0)
    all_env_k, all_pol_k = episode_keys(seed, 0, num_episodes)
    order = episode_order(params, all_env_k, batch_size,
                          sort=pol.jittable and pol.lane_independent and not record_paths)
    chunks: list[dict[str, np.ndarray]] = []
    done = 0
    while done < num_episodes:
        n = min(batch_size, num_episodes - done)
        idx = order[done:done + n]
        env_k, pol_k = all_env_k[idx], all_pol_k[idx]
        rec = record_paths > done
        if pol.jittable:
            out = jax.device_get(fn(env_k, pol_k))
            if not rec:
                out.pop("paths", None)
                out.pop("targets", None)
        else:
            out = _run_callable(pol, params, env_k, rec)
        bad = np.asarray(out["bad_step"])
        if np.any(bad >= 0):
            i = int(np.argmax(bad >= 0))
            raise PolicyError(
                f"policy {pol.name!r} returned a non-finite or out-of-range action at step "
                f"{int(bad[i])} of episode {int(idx[i])} (seed {seed})"
            )
        chunks.append(out)
        done += n
        if progress is not None:
            progress(done, num_episodes)

    back = np.argsort(order)  # episode e's row among the batches' outputs

    def cat(k):
        return np.concatenate([np.asarray(c[k]) for c in chunks], axis=0)[back]

    k = min(record_paths, num_episodes)
    paths = targets = None
    if k:
        paths = np.concatenate([c["paths"] for c in chunks if "paths" in c])[:k]
        targets = np.concatenate([c["targets"] for c in chunks if "targets" in c])[:k]
    return EpisodeResults(
        policy=pol.name, seed=seed, params=params, episode=np.arange(num_episodes),
        num_targets=cat("num_targets").astype(np.int64), budget=cat("budget").astype(np.int64),
        episode_return=cat("episode_return").astype(np.float64),
        max_available=cat("max_available").astype(np.float64),
        obs_count=cat("obs_count").astype(np.int64), final_entropy=cat("final_entropy"),
        paths=paths, targets=targets,
    )
