"""The one rollout: how an episode is keyed and run, for everything above the core.

The evaluation harness, the training evaluator, the figures and the videos all
run episodes through this module, so "a video shows the harness's episode" holds
by construction.

**Keys.** Episode ``e`` of a run with seed ``s`` is drawn from
``k = fold_in(PRNGKey(s), e)``: the environment's stream key is ``fold_in(k, 0)``
(consumed by :func:`reload.sim.core.reset_stream` / ``step_stream``) and the
policy's is ``fold_in(k, 1)``, folded with the step index ``t`` at every step
(:func:`episode_keys`). So every policy run with the same seed sees the same
worlds, budgets and target counts, and the same detector noise at every step
where its actions agree with another's (common random numbers: the noise at step
``t`` never depends on the actions).

**Steps.** :func:`rollout` is one ``lax.scan`` over ``max_budget`` steps (a static
length, so a batch of episodes with different budgets runs under one ``vmap``).
A step is taken only while the episode is alive (budget left); after that the
key, observation, state and policy memory stay as they were
(:func:`step_alive`). With ``until_done`` and nothing to record, the loop
stops once the episode has ended (a batch under ``vmap``: once all of its
episodes have): the same steps, fewer idle ones. XLA compiles that loop's body
apart from the scan's, so the harness uses it only for policies checked to give
the same bits either way (``Policy.lane_independent``). An action is
checked by its format (``is_valid``); the first step with an invalid one is
reported, not raised, since this runs under ``jit``. ``record="pose"`` keeps
the robot's pose after every step; ``record="steps"`` keeps every state, reward
and the detections' info (what a video draws).

:func:`rollout_callable` runs the same steps for a NumPy policy called between
jitted steps (a batch of episodes at a time).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core, registry
from reload.sim.params import SimParams

Array = jax.Array
RECORD = (None, "pose", "steps")
# act(key, obs, carry, state) -> (action, carry): a policy bound to its params
ActFn = Callable[[Array, Array, Any, core.SimState], tuple[Array, Any]]


def episode_key(seed: int, episode: int) -> tuple[Array, Array]:
    """``(env_key, policy_key)`` of episode ``episode`` of seed ``seed``."""
    k = jax.random.fold_in(jax.random.PRNGKey(seed), episode)
    return jax.random.fold_in(k, 0), jax.random.fold_in(k, 1)


def episode_keys(seed: int, start: int, count: int) -> tuple[Array, Array]:
    """``(env_keys, policy_keys)``, each ``(count, 2)``, of episodes
    ``start .. start + count - 1`` of seed ``seed`` (as :func:`episode_key`)."""
    # one jitted call: eagerly, each fold_in would compile on its own (docs/speed.md)
    return _episode_keys(jax.random.PRNGKey(seed), jnp.int32(start), int(count))


@functools.partial(jax.jit, static_argnums=2)
def _episode_keys(base: Array, start: Array, count: int) -> tuple[Array, Array]:
    ek = jax.vmap(lambda e: jax.random.fold_in(base, e))(start + jnp.arange(count))
    env_k = jax.vmap(lambda k: jax.random.fold_in(k, 0))(ek)
    pol_k = jax.vmap(lambda k: jax.random.fold_in(k, 1))(ek)
    return env_k, pol_k


def step_alive(key: Array, obs: Array, state: core.SimState, action: Array,
               params: SimParams) -> tuple[Array, Array, core.SimState, Array, dict, Array]:
    """One step of a live episode, nothing for an ended one: ``(key, obs, state,
    reward, info, alive)``, where an ended episode (no budget left) keeps its key,
    observation and state and gets reward 0. Works for one episode; ``vmap`` it
    for a batch."""
    alive = state.budget > 0
    nkey, nobs, nstate, reward, _, info = core.step_stream(key, state, action, params)
    pick = lambda a, b: jnp.where(alive, a, b)  # noqa: E731
    return (pick(nkey, key), pick(nobs, obs), jax.tree.map(pick, nstate, state),
            jnp.where(alive, reward, 0.0), info, alive)


class Rollout(NamedTuple):
    """What :func:`rollout` returns for one episode."""

    first: core.SimState  # the state after reset
    final: core.SimState  # the state at the end of the budget
    bad_step: Array  # () int32: first step (1-based) with an invalid action, -1 if none
    poses: Array | None  # (max_budget + 1, 3) x, y, heading from the start (record="pose")
    steps: dict[str, Any] | None  # per step (record="steps"): state, reward, info, alive


def rollout(env_key: Array, policy_key: Array, act: ActFn, carry: Any, params: SimParams,
            record: str | None = None, until_done: bool = False) -> Rollout:
    """Run one episode of ``act`` (``act(key, obs, carry, state) -> (action, carry)``,
    the policy's memory starting at ``carry``) from the stream key ``env_key``; the
    policy's key at step ``t`` is ``fold_in(policy_key, t)``. Pure JAX: ``jit`` and
    ``vmap`` it."""
    if record not in RECORD:
        raise ValueError(f"rollout: record={record!r} must be one of {RECORD}")
    valid = registry.action_format(params).is_valid
    key, obs, state = core.reset_stream(env_key, params)

    def body(c, t):
        key, obs, state, carry, bad = c
        alive = state.budget > 0
        action, new_carry = act(jax.random.fold_in(policy_key, t), obs, carry, state)
        bad = jnp.where(alive & ~valid(action) & (bad < 0), t + 1, bad)
        nkey, nobs, nstate, reward, info, _ = step_alive(key, obs, state, action, params)
        carry = jax.tree.map(lambda a, b: jnp.where(alive, a, b), new_carry, carry)
        out = None
        if record == "pose":
            out = jnp.concatenate([nstate.robot_pos, nstate.robot_heading[None]])
        elif record == "steps":
            out = {"state": nstate, "reward": reward, "alive": alive,
                   "info": {k: info[k] for k in ("mean_entropy", "in_view", "confidence")}}
        return (nkey, nobs, nstate, carry, bad), out

    init = (key, obs, state, carry, jnp.array(-1, jnp.int32))
    if until_done and record is None:
        # stop when the episode ends (under vmap, when every episode of the batch
        # has), rather than idle to max_budget; the steps taken are the scan's
        def more(c):
            return (c[0][2].budget > 0) & (c[1] < params.max_budget)

        def step(c):
            return body(c[0], c[1])[0], c[1] + 1

        (_, _, final, _, bad), _ = jax.lax.while_loop(more, step, (init, jnp.array(0, jnp.int32)))
        return Rollout(state, final, bad, None, None)
    (_, _, final, _, bad), rec = jax.lax.scan(body, init, jnp.arange(params.max_budget))
    poses = steps = None
    if record == "pose":
        start = jnp.concatenate([state.robot_pos, state.robot_heading[None]])
        poses = jnp.concatenate([start[None], rec], axis=0)
    elif record == "steps":
        steps = rec
    return Rollout(state, final, bad, poses, steps)


def episode_outcome(first: core.SimState, final: core.SimState, params: SimParams) -> dict:
    """The per-episode results every caller reports: M, B, return, max available,
    each target's observation count and final mean entropy (0 in unused slots),
    and the targets (x, y, facing, class)."""
    return {
        "num_targets": final.num_targets,
        "budget": final.initial_budget,
        "episode_return": final.episode_return,
        "max_available": core.max_available(final.initial_budget, params),
        "obs_count": final.obs_count,
        "final_entropy": jnp.where(core.target_mask(final, params), core.mean_entropy(final),
                                   0.0),
        "targets": jnp.concatenate(
            [first.target_pos, first.target_heading[..., None],
             first.target_class[..., None].astype(jnp.float32)], axis=-1),
    }


def rollout_callable(env_keys: Array, act_batch: Callable[[np.ndarray, int], Any],
                     params: SimParams, record: str | None = None) -> dict[str, Any]:
    """Run a batch of episodes (``env_keys`` ``(n, 2)``) of a NumPy policy:
    ``act_batch(obs (n, obs_size), t) -> actions`` (already checked, in the action
    format) is called between jitted steps, which are :func:`step_alive` under
    ``vmap``; stops when every episode has ended. Returns :func:`episode_outcome`
    as NumPy arrays, plus ``poses`` ``(n, max_budget + 1, 3)`` for
    ``record="pose"`` (the last pose repeated after an episode's end) or ``steps``
    for ``record="steps"`` (as :func:`rollout`'s, with a leading batch axis, for the
    steps taken)."""
    if record not in RECORD:
        raise ValueError(f"rollout_callable: record={record!r} must be one of {RECORD}")
    reset_b, step_b = _batched_fns(params)
    keys, obs, states = reset_b(env_keys)
    first = states

    def pose(st):
        return np.concatenate([np.asarray(st.robot_pos), np.asarray(st.robot_heading)[:, None]],
                              1)

    poses, steps = [pose(states)], []
    for t in range(params.max_budget):
        if not np.any(np.asarray(states.budget) > 0):
            break
        a = act_batch(np.asarray(obs), t)
        keys, obs, states, reward, info, alive = step_b(keys, obs, states, jnp.asarray(a))
        if record == "pose":
            poses.append(pose(states))
        elif record == "steps":
            steps.append(jax.device_get({"state": states, "reward": reward, "alive": alive,
                                         "info": {k: info[k] for k in
                                                  ("mean_entropy", "in_view", "confidence")}}))
    out = jax.device_get(jax.vmap(lambda f, s: episode_outcome(f, s, params))(first, states))
    if record == "pose":
        p = np.stack(poses, axis=1)
        pad = params.max_budget + 1 - p.shape[1]
        out["poses"] = np.concatenate([p, np.repeat(p[:, -1:], pad, axis=1)], axis=1)
    elif record == "steps":
        out["first"] = jax.device_get(first)
        out["steps"] = jax.tree.map(lambda *xs: np.stack(xs, axis=1), *steps)
    return out


_BATCHED: dict[SimParams, tuple[Callable, Callable]] = {}


def _batched_fns(params: SimParams) -> tuple[Callable, Callable]:
    """Jitted batched reset and :func:`step_alive` for ``params`` (cached)."""
    if params not in _BATCHED:
        reset_b = jax.jit(jax.vmap(lambda k: core.reset_stream(k, params)))
        step_b = jax.jit(jax.vmap(lambda k, o, s, a: step_alive(k, o, s, a, params)))
        _BATCHED[params] = (reset_b, step_b)
    return _BATCHED[params]
