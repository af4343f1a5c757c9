"""The evaluation harness: run any policy on a fixed, seeded set of episodes.

Episode ``e`` of a run with seed ``s`` is drawn from ``fold_in(PRNGKey(s), e)``:
the environment's stream key is ``fold_in(that, 0)`` and the policy's is
``fold_in(that, 1)``. So every policy evaluated with the same seed sees the same
worlds, budgets and target counts, and the same detector noise at every step
where its actions agree with another's (common random numbers: the noise at
step ``t`` never depends on the actions). Episodes run batched: ``vmap`` over
episodes, ``lax.scan`` over ``max_budget`` steps, one ``jit`` per batch.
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
from reload.sim.params import SimParams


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


def _episode_keys(seed: int, start: int, count: int) -> tuple[jax.Array, jax.Array]:
    base = jax.random.PRNGKey(seed)
    ek = jax.vmap(lambda e: jax.random.fold_in(base, e))(jnp.arange(start, start + count))
    env_k = jax.vmap(lambda k: jax.random.fold_in(k, 0))(ek)
    pol_k = jax.vmap(lambda k: jax.random.fold_in(k, 1))(ek)
    return env_k, pol_k


def _check_action_shape(policy: Policy, params: SimParams) -> None:
    obs_s = jax.ShapeDtypeStruct((params.obs_size,), jnp.float32)
    state_s = jax.eval_shape(lambda k: core.reset(k, params)[1], jax.random.PRNGKey(0))
    carry_s = jax.eval_shape(lambda: policy.init(params))
    out = jax.eval_shape(lambda k, o, c, s: policy.act(k, o, c, s, params)[0],
                         jax.random.PRNGKey(0), obs_s, carry_s, state_s)
    want = (2,) if params.action == "continuous" else ()
    if out.shape != want:
        raise PolicyError(
            f"policy {policy.name!r} returned actions of shape {out.shape} at step 1; "
            f"the {params.action} action format needs shape {want}"
        )


def make_batch_rollout(policy: Policy, params: SimParams, record_paths: bool) -> Callable:
    """A jitted function ``(env_keys, policy_keys) -> per-episode outputs``."""
    horizon = params.max_budget
    is_cont = params.action == "continuous"

    def one_episode(env_key, pol_key):
        key, obs, state = core.reset_stream(env_key, params)
        carry = policy.init(params)

        def body(c, t):
            key, obs, state, carry, bad = c
            alive = state.budget > 0
            action, new_carry = policy.act(jax.random.fold_in(pol_key, t), obs, carry, state,
                                           params)
            if is_cont:
                finite = jnp.all(jnp.isfinite(action))
            else:
                finite = (action >= 0) & (action <= 4)
            bad = jnp.where(alive & ~finite & (bad < 0), t + 1, bad)
            nkey, nobs, nstate, _, _, _ = core.step_stream(key, state, action, params)
            pick = lambda a, b: jnp.where(alive, a, b)  # noqa: E731
            nstate = jax.tree.map(pick, nstate, state)
            out = (pick(nkey, key), pick(nobs, obs), nstate,
                   jax.tree.map(pick, new_carry, carry), bad)
            pose = jnp.concatenate([nstate.robot_pos, nstate.robot_heading[None]])
            return out, pose if record_paths else None

        init = (key, obs, state, carry, jnp.array(-1, jnp.int32))
        (key, obs, final, carry, bad), poses = jax.lax.scan(body, init, jnp.arange(horizon))
        out = {
            "num_targets": final.num_targets,
            "budget": final.initial_budget,
            "episode_return": final.episode_return,
            "max_available": core.max_available(final.initial_budget, params),
            "obs_count": final.obs_count,
            "final_entropy": jnp.where(core.target_mask(final, params), core.mean_entropy(final),
                                       0.0),
            "bad_step": bad,
        }
        if record_paths:
            start = jnp.concatenate([state.robot_pos, state.robot_heading[None]])
            out["paths"] = jnp.concatenate([start[None], poses], axis=0)
            out["targets"] = jnp.concatenate(
                [final.target_pos, final.target_heading[:, None],
                 final.target_class[:, None].astype(jnp.float32)], axis=-1)
        return out

    return jax.jit(jax.vmap(one_episode))


def _run_callable(policy: CallablePolicy, params: SimParams, env_k: jax.Array,
                  record_paths: bool) -> dict[str, np.ndarray]:
    """Step a batch of episodes with a NumPy policy between jitted env steps."""
    from reload.envs.spaces import ActionError, validate_actions

    n = env_k.shape[0]
    reset_b = jax.jit(jax.vmap(lambda k: core.reset_stream(k, params)))

    @jax.jit
    def step_b(keys, obs, states, actions):
        alive = states.budget > 0
        nk, no, ns, _, _, _ = jax.vmap(lambda k, s, a: core.step_stream(k, s, a, params))(
            keys, states, actions)
        sel = lambda a, b: jnp.where(alive.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)  # noqa
        return sel(nk, keys), sel(no, obs), jax.tree.map(sel, ns, states)

    keys, obs, states = reset_b(env_k)
    first = states
    def pose(st):
        return np.concatenate([np.asarray(st.robot_pos), np.asarray(st.robot_heading)[:, None]], 1)

    poses = [pose(states)]
    for t in range(params.max_budget):
        if not np.any(np.asarray(states.budget) > 0):
            break
        try:
            a = validate_actions(policy.act_batch(np.asarray(obs)), params, batch=n,
                                 where=f"policy {policy.name!r} at step {t + 1}")
        except ActionError as e:
            raise PolicyError(str(e)) from None
        keys, obs, states = step_b(keys, obs, states, jnp.asarray(a))
        if record_paths:
            poses.append(pose(states))
    out = {
        "num_targets": np.asarray(states.num_targets),
        "budget": np.asarray(states.initial_budget),
        "episode_return": np.asarray(states.episode_return),
        "max_available": np.asarray(core.max_available(states.initial_budget, params)),
        "obs_count": np.asarray(states.obs_count),
        "final_entropy": np.asarray(jax.vmap(
            lambda s: jnp.where(core.target_mask(s, params), core.mean_entropy(s), 0.0))(states)),
        "bad_step": np.full(n, -1),
    }
    if record_paths:
        p = np.stack(poses, axis=1)
        pad = params.max_budget + 1 - p.shape[1]
        out["paths"] = np.concatenate([p, np.repeat(p[:, -1:], pad, axis=1)], axis=1)
        out["targets"] = np.concatenate(
            [np.asarray(first.target_pos), np.asarray(first.target_heading)[..., None],
             np.asarray(first.target_class)[..., None].astype(np.float32)], axis=-1)
    return out


BATCH_SIZE = 250  # episodes per vmapped batch, everywhere by default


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

    Episodes run ``batch_size`` at a time under ``vmap``. Keep the default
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
    if getattr(pol, "params_override", None) is not None:
        params = pol.params_override(params)
    if pol.jittable:
        _check_action_shape(pol, params)
        fn = make_batch_rollout(pol, params, record_paths > 0)
    chunks: list[dict[str, np.ndarray]] = []
    done = 0
    while done < num_episodes:
        n = min(batch_size, num_episodes - done)
        env_k, pol_k = _episode_keys(seed, done, n)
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
                f"{int(bad[i])} of episode {done + i} (seed {seed})"
            )
        chunks.append(out)
        done += n
        if progress is not None:
            progress(done, num_episodes)

    def cat(k):
        return np.concatenate([np.asarray(c[k]) for c in chunks], axis=0)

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
