"""One protocol for every policy: baselines, planners, trained checkpoints and a
user's own function.

A :class:`Policy` acts for **one** environment as pure JAX functions, so the
evaluation harness can ``vmap`` it over many episodes and ``jit`` whole
rollouts::

    carry = policy.init(params)                       # per-episode memory (a pytree)
    action, carry = policy.act(key, obs, carry, state, params)

``state`` is the simulator's true :class:`~reload.sim.core.SimState`. Only
policies with ``uses_state = True`` (the oracle) may read anything of it beyond
what the observation holds; every other policy must act on ``obs`` alone (the
harness passes ``state`` to all, so that the interface is one).

A user's NumPy function works too: :class:`CallablePolicy` wraps
``fn(obs_batch) -> action_batch``; the harness then steps the simulator batched
under jit and calls the function between steps (``jittable = False``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core
from reload.sim.params import SimParams


class ObsView(NamedTuple):
    """The observation decoded, whatever its format (docs/semantics.md section 5), for one env."""

    budget: jax.Array  # () remaining steps
    num_targets: jax.Array  # () M
    dx: jax.Array  # (T,) body-frame offset, to the right
    dy: jax.Array  # (T,) body-frame offset, forward
    entropy: jax.Array  # (T,) Hbar_m (0 in unused slots)
    mask: jax.Array  # (T,) bool, slot in use

    @property
    def distance(self) -> jax.Array:
        return jnp.sqrt(self.dx**2 + self.dy**2)

    @property
    def heading_error(self) -> jax.Array:
        """Bearing to each target minus the heading, degrees in (-180, 180]
        (positive = to the left, counter-clockwise)."""
        return jnp.rad2deg(jnp.arctan2(-self.dx, self.dy))


def view(obs: jax.Array, params: SimParams) -> ObsView:
    """Decode one observation vector (relative or absolute format)."""
    t = params.max_targets
    budget, m = obs[0], obs[1]
    mask = jnp.arange(t) < m
    if params.observation == "relative":
        dx, dy, h = obs[2 : 2 + t], obs[2 + t : 2 + 2 * t], obs[2 + 2 * t : 2 + 3 * t]
    else:
        x, y, heading = obs[2], obs[3], obs[4]
        tx, ty, h = obs[5 : 5 + t], obs[5 + t : 5 + 2 * t], obs[5 + 2 * t : 5 + 3 * t]
        rad = jnp.deg2rad(heading)
        ddx, ddy = tx - x, ty - y
        dx = jnp.where(mask, ddx * jnp.sin(rad) - ddy * jnp.cos(rad), 0.0)
        dy = jnp.where(mask, ddx * jnp.cos(rad) + ddy * jnp.sin(rad), 0.0)
    return ObsView(budget, m, dx, dy, h, mask)


class Policy:
    """Base class. Subclasses set ``name`` and override :meth:`act` (and
    :meth:`init` if they keep memory across steps)."""

    name: str = "policy"
    jittable: bool = True
    uses_state: bool = False

    def init(self, params: SimParams) -> Any:
        """Memory at the start of an episode (a pytree; ``()`` if none)."""
        return ()

    def act(self, key: jax.Array, obs: jax.Array, carry: Any, state: core.SimState,
            params: SimParams) -> tuple[jax.Array, Any]:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


def twist_or_discrete(v: jax.Array, w: jax.Array, params: SimParams) -> jax.Array:
    """A twist (v, w) in the env's action format: continuous as is, discrete as
    the closest of the 5 actions (turn first while the turn is larger than half
    a discrete turn step, else drive)."""
    if params.action == "continuous":
        return jnp.stack([v, w]).astype(jnp.float32)
    turn_deg = w * params.angular_step
    move_units = v * params.linear_step
    half_turn = 0.5 * params.discrete_turn
    half_move = 0.5 * params.discrete_move
    return jnp.where(
        jnp.abs(turn_deg) > half_turn,
        jnp.where(turn_deg > 0, 3, 1),
        jnp.where(move_units > half_move, 2, jnp.where(move_units < -half_move, 4, 0)),
    ).astype(jnp.int32)


class RandomPolicy(Policy):
    """Uniform samples from the action space every step (docs/semantics.md section 6)."""

    name = "random"

    def act(self, key, obs, carry, state, params):
        if params.action == "discrete":
            return jax.random.randint(key, (), 0, 5, dtype=jnp.int32), carry
        return jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0), carry


class CallablePolicy(Policy):
    """Wrap a user's function ``fn(obs_batch: np.ndarray) -> actions``.

    The function sees a batch of observations, shape (num_envs, obs_dim), and
    returns a batch of actions: shape (num_envs, 2) floats for the continuous
    twist or (num_envs,) integers for the discrete variant.
    """

    jittable = False

    def __init__(self, fn: Callable[[np.ndarray], Any], name: str | None = None):
        if not callable(fn):
            raise TypeError(f"CallablePolicy needs a callable, got {type(fn).__name__}")
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "callable")

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.fn(obs))
