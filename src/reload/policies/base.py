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
from typing import Any

import jax
import numpy as np

from reload.sim import core
from reload.sim.actions import action_format
from reload.sim.observations import ObsView, observation_format
from reload.sim.params import SimParams

__all__ = ["CallablePolicy", "ObsView", "Policy", "RandomPolicy", "twist_or_discrete", "view"]


def view(obs: jax.Array, params: SimParams) -> ObsView:
    """Decode one observation vector by its format (:meth:`ObservationFormat.decode`)."""
    return observation_format(params).decode(obs, params)


class Policy:
    """Base class. Subclasses set ``name`` and override :meth:`act` (and
    :meth:`init` if they keep memory across steps)."""

    name: str = "policy"
    jittable: bool = True
    uses_state: bool = False
    #: each episode's actions are the same to the bit whichever episodes share its
    #: batch, and wherever in the batch it runs (at a given batch width), so the
    #: harness may group episodes by budget (checked for the built-in rules and
    #: planners; a network's matrix products are not assumed to be)
    lane_independent: bool = False
    #: the most episodes the harness runs in one vmapped batch (``None``: as many as
    #: it is asked to); a policy whose every step vmaps much more work per episode
    #: (a search over simulated futures) caps it to keep the batch in cache
    max_batch: int | None = None

    def init(self, params: SimParams) -> Any:
        """Memory at the start of an episode (a pytree; ``()`` if none)."""
        return ()

    def cache_key(self) -> Any:
        """A hashable value that determines what :meth:`init` and :meth:`act` compute,
        or ``None`` (the default) if there is none. Two policies with the same key
        may share compiled rollouts (the harness keeps them across calls)."""
        return None

    def params_override(self, params: SimParams) -> SimParams:
        """The environment this policy must be run in, given the one asked for: the
        same, unless the policy can act only in some formats (a trained network
        sets its observation and action format here)."""
        return params

    def act(self, key: jax.Array, obs: jax.Array, carry: Any, state: core.SimState,
            params: SimParams) -> tuple[jax.Array, Any]:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


def twist_or_discrete(v: jax.Array, w: jax.Array, params: SimParams) -> jax.Array:
    """A twist (v, w) in the env's action format (:meth:`ActionFormat.from_twist`:
    continuous as is, discrete as the closest of its actions)."""
    return action_format(params).from_twist(v, w, params)


class RandomPolicy(Policy):
    """Uniform samples from the action space every step (docs/semantics.md section 6)."""

    name = "random"
    lane_independent = True

    def cache_key(self):
        return (type(self), self.name)

    def act(self, key, obs, carry, state, params):
        return action_format(params).sample(key, params), carry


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
