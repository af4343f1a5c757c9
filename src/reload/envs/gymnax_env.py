"""SimpleSim as a gymnax 0.0.9 :class:`~gymnax.environments.environment.Environment`
(for rejax and any other gymnax-style training library).

The environment wraps the pure core (:mod:`reload.sim.core`); ``step`` (inherited
from gymnax) auto-resets when an episode ends. ``done`` is True at the end of the
budget: the budget and M are in the observation, so treating it as terminal is
correct for bootstrapping.

``normalize=True`` (the default) scales the observation to roughly [-1, 1] with
the fixed constants of its format (:meth:`reload.sim.observations.ObservationFormat.scale`:
budget / max_budget, M / max_targets, offsets / world diagonal, absolute
positions / world size, heading / 360, the entropies as they are). A fixed scale
(rather than running statistics) keeps a trained policy a pure function of the
raw observation: the same network input is built by
:class:`reload.policies.trained.TrainedPolicy` before its network.
``features`` adds fixed functions of the observation (the format's ``features``:
"polar", and "near" for resolution within a target's radius), and
``reward="redistributed"`` pays the thesis reward when it is earned, with the
same return per episode (:mod:`reload.envs.reward`); both are for training. Its
states keep no ``prob_sum`` (it stays 0: nothing in training reads it; the
Gymnasium fronts keep it).

    env = SimpleSimGymnax(SimParams())
    obs, state = env.reset(key, env.default_params)
    obs, state, reward, done, info = env.step(key, state, action, env.default_params)
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

from reload.envs.reward import REWARDS, reward_part
from reload.policies.features import FEATURES, check_features, feature_size, obs_features
from reload.sim import core
from reload.sim.actions import action_format
from reload.sim.observations import observation_format
from reload.sim.params import SimParams

__all__ = ["EnvParams", "SimpleSimGymnax"]


@struct.dataclass
class EnvParams:
    """gymnax-style params: the (static) SimParams plus the episode cap that
    gymnax/rejax read (``max_steps_in_episode`` = ``max_budget``)."""

    sim: SimParams = struct.field(pytree_node=False, default=SimParams())
    max_steps_in_episode: int = struct.field(pytree_node=False, default=400)


class SimpleSimGymnax(environment.Environment):
    """SimpleSim for gymnax-style libraries. The :class:`SimParams` are fixed at
    construction (they are static: shapes depend on them); ``default_params``
    carries them so that rejax's ``env_params`` is consistent."""

    def __init__(self, sim: SimParams | None = None, normalize: bool = True,
                 features: str = "raw", reward: str = "thesis"):
        super().__init__()
        if reward not in REWARDS:
            raise ValueError(f"reward={reward!r}: must be one of {tuple(REWARDS)}")
        self.reward = reward
        self.sim = sim or SimParams()
        self.normalize = bool(normalize)
        if features not in FEATURES:
            raise ValueError(f"features={features!r}: must be one of {FEATURES}")
        if features != "raw" and not self.normalize:
            raise ValueError("features other than 'raw' need normalize=True")
        check_features(observation_format(self.sim), features)
        self.features = features

    # gymnax hashes ``self`` as a static argument of its jitted step/reset
    def __hash__(self) -> int:
        return hash((type(self), self.sim, self.normalize, self.features, self.reward))

    def __eq__(self, other: object) -> bool:
        return (type(other) is type(self) and other.sim == self.sim
                and other.normalize == self.normalize and other.features == self.features
                and other.reward == self.reward)

    @property
    def default_params(self) -> EnvParams:
        return EnvParams(sim=self.sim, max_steps_in_episode=self.sim.max_budget)

    @property
    def name(self) -> str:
        return f"SimpleSim-{self.sim.action}-{self.sim.observation}"

    @property
    def num_actions(self) -> int:
        return action_format(self.sim).output_size

    def _obs(self, obs: jax.Array) -> jax.Array:
        if not self.normalize:
            return obs
        if obs.ndim == 1:
            return obs_features(obs, self.sim, self.features)
        return jax.vmap(lambda o: obs_features(o, self.sim, self.features))(obs)

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, core.SimState]:
        obs, state = core.reset(key, self.sim)
        return self._obs(obs), state

    def step_env(self, key: jax.Array, state: core.SimState, action: Any,
                 params: EnvParams) -> tuple[jax.Array, core.SimState, jax.Array, jax.Array,
                                             dict[str, Any]]:
        before = state
        # training reads no prob_sum (the renderer's fig. 4.3), so it is not kept
        obs, state, reward, done, info = core.step(key, state, action, self.sim, prob_sum=False)
        info = {"max_available": info["max_available"], "return": state.episode_return}
        reward = reward_part(self.reward).step_reward(reward, before, state.budget, self.sim)
        return self._obs(obs), state, reward, done, info

    def step_batch(self, keys: jax.Array, state: core.SimState, action: Any,
                   params: EnvParams | None = None, max_resets: int | None = None):
        """``jax.vmap(self.step, in_axes=(0, 0, 0, None))`` over a batch of envs (the
        leading axis of ``keys``, ``state`` and ``action``), with the same results (the
        same integers and flags; under numerics 2 the floats of the two programs may
        differ in the last bits, as XLA compiles the detector's entropy in each), but
        drawing new episodes only for the envs whose episode ended.

        gymnax's ``step`` resets every env at every step and keeps the reset where
        ``done``: under ``vmap``, a whole batch of resets per step for the 1 env in
        about 200 whose episode ends. Here the ended envs are gathered, at most
        ``max_resets`` at a time (by default a 16th of the batch), reset from the
        keys ``step`` would use, and scattered back, in a ``while_loop`` that runs
        until none is left (under a further ``vmap``, the trainers' seeds, as many
        rounds as the busiest lane needs). Not :func:`reload.sim.core.reset_where_done`:
        inside rejax's training step its ``cond`` compiled the reset observation's
        features to other last bits, which the test that trains both ways caught.
        rejax's algorithms step through it (:mod:`reload.train.rejax_backend`).
        """
        if params is None:
            params = self.default_params
        n = keys.shape[0]
        k = max(1, n // 16) if max_resets is None else int(max_resets)
        pairs = jax.vmap(jax.random.split)(keys)  # what gymnax's step splits each key into
        key_step, key_reset = pairs[:, 0], pairs[:, 1]
        obs, state, reward, done, info = jax.vmap(self.step_env, in_axes=(0, 0, 0, None))(
            key_step, state, action, params)

        def reset_some(carry):
            obs, state, pending = carry
            idx = jnp.nonzero(pending, size=k, fill_value=n)[0]  # n: nothing to do
            obs_re, state_re = jax.vmap(self.reset_env, in_axes=(0, None))(
                key_reset[jnp.minimum(idx, n - 1)], params)

            def put(a, b):
                return a.at[idx].set(b, mode="drop")

            return (put(obs, obs_re), jax.tree.map(put, state, state_re),
                    pending.at[idx].set(False, mode="drop"))

        obs, state, _ = jax.lax.while_loop(lambda c: jnp.any(c[2]), reset_some,
                                           (obs, state, done))
        return obs, state, reward, done, info

    def is_terminal(self, state: core.SimState, params: EnvParams) -> jax.Array:
        return state.budget <= 0

    def action_space(self, params: EnvParams | None = None):
        fmt = action_format(self.sim)
        if fmt.discrete:
            space = spaces.Discrete(fmt.num_actions)
            # gymnax says jnp.int_ (int64), which JAX without x64 truncates to int32 with a
            # UserWarning wherever it is used as a dtype (rejax's replay buffer): say int32,
            # the actions' dtype (the same arrays, without the warning)
            space.dtype = jnp.int32
            return space
        return spaces.Box(-1.0, 1.0, fmt.shape, jnp.float32)

    def observation_space(self, params: EnvParams | None = None):
        if self.normalize:
            return spaces.Box(-2.0, 2.0, (feature_size(self.sim, self.features),), jnp.float32)
        return spaces.Box(-jnp.inf, jnp.inf, (self.sim.obs_size,), jnp.float32)
