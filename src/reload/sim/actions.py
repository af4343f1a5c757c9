"""Action formats: one class each, chosen by ``SimParams.action``: ``continuous``
(a twist in [-1, 1]^2) and ``discrete`` (five moves), and their registration.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import registry

if TYPE_CHECKING:
    from reload.sim.params import SimParams

Array = jax.Array


class ActionError(ValueError):
    """An action given to a SimpleSim front end is malformed."""


class ActionFormat:
    """Base class of action formats. Subclasses set ``name``, ``shape`` (of one
    action), ``dtype`` and ``num_actions`` (None for a continuous format), and
    implement ``to_twist``, ``from_twist``, ``is_valid``, ``validate``, ``sample``
    and ``space``."""

    name: str = ""
    shape: tuple[int, ...] = ()
    dtype: Any = jnp.float32
    num_actions: int | None = None

    @property
    def discrete(self) -> bool:
        return self.num_actions is not None

    @property
    def output_size(self) -> int:
        """Numbers a policy network outputs for one action (logits or a mean)."""
        return self.num_actions if self.discrete else int(np.prod(self.shape))

    def to_twist(self, action: Array, params: SimParams) -> tuple[Array, Array]:
        """``(linear units, angular degrees)`` of one step; out-of-range actions are
        clipped, non-finite ones taken as 0 (stay)."""
        raise NotImplementedError

    def from_twist(self, v: Array, w: Array, params: SimParams) -> Array:
        """A twist ``(v, w)`` in [-1, 1]^2 (units of 20 and 20 deg) in this format."""
        raise NotImplementedError

    def is_valid(self, action: Array) -> Array:
        """() bool under jit: a finite, in-range action."""
        raise NotImplementedError

    def validate(self, action: Any, params: SimParams, batch: int | None = None,
                 where: str = "action") -> np.ndarray:
        """Check and clip actions from Python; a NumPy array ready for the core, or
        :class:`ActionError` naming ``where`` and what is wrong."""
        raise NotImplementedError

    def sample(self, key: Array, params: SimParams) -> Array:
        """A uniform random action (the random baseline)."""
        raise NotImplementedError

    def space(self, params: SimParams):
        """The Gymnasium action space."""
        raise NotImplementedError


class ContinuousAction(ActionFormat):
    """A twist ``(v, w)`` in [-1, 1]^2: drive 20 v units, then turn 20 w degrees (semantics §2)."""

    name = "continuous"
    shape = (2,)
    dtype = jnp.float32

    def to_twist(self, action, params):
        a = jnp.asarray(action, jnp.float32).reshape(2)
        a = jnp.clip(jnp.where(jnp.isfinite(a), a, 0.0), -1.0, 1.0)
        return params.linear_step * a[0], params.angular_step * a[1]

    def from_twist(self, v, w, params):
        return jnp.stack([v, w]).astype(jnp.float32)

    def is_valid(self, action):
        return jnp.all(jnp.isfinite(action))

    def validate(self, action, params, batch=None, where="action"):
        a = np.asarray(action)
        if batch is None and a.shape == (2,) and a.dtype.kind in "fiu":
            # fast path for one twist (the single env's hot path): plain floats
            # are several times cheaper than NumPy ufuncs on two numbers
            v, w = float(a[0]), float(a[1])
            if not (math.isfinite(v) and math.isfinite(w)):
                raise ActionError(f"{where}: actions must be finite, got {[v, w]}")
            return np.array([min(1.0, max(-1.0, v)), min(1.0, max(-1.0, w))], np.float32)
        want = (2,) if batch is None else (batch, 2)
        if a.shape != want:
            raise ActionError(f"{where}: expected shape {want} for a continuous twist (v, w), "
                              f"got shape {a.shape}")
        if a.dtype.kind not in "fiu":
            raise ActionError(f"{where}: expected a real-valued (float) array, got dtype {a.dtype}")
        if not np.isfinite(a).all():
            raise ActionError(f"{where}: actions must be finite, got {a.tolist()}")
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def sample(self, key, params):
        return jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)

    def space(self, params):
        from gymnasium import spaces

        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class DiscreteAction(ActionFormat):
    """Five actions (the thesis's DQN variant): 0 stay, 1 turn right
    ``discrete_turn`` degrees, 2 forward ``discrete_move`` units, 3 turn left,
    4 backward."""

    name = "discrete"
    shape = ()
    dtype = jnp.int32
    num_actions = 5

    def moves(self, params) -> tuple[np.ndarray, np.ndarray]:
        """(drive units, turn degrees) of each action, by index (float32 NumPy)."""
        m, t = params.discrete_move, params.discrete_turn
        return (np.array([0.0, 0.0, m, 0.0, -m], np.float32),
                np.array([0.0, -t, 0.0, t, 0.0], np.float32))

    def to_twist(self, action, params):
        a = jnp.clip(jnp.asarray(action).astype(jnp.int32).reshape(()), 0, self.num_actions - 1)
        move, turn = (jnp.asarray(x) for x in self.moves(params))
        return move[a], turn[a]

    def from_twist(self, v, w, params):
        """The closest of the 5 actions: turn first while the turn is larger than
        half a discrete turn step, else drive."""
        turn_deg = w * params.angular_step
        move_units = v * params.linear_step
        half_turn = 0.5 * params.discrete_turn
        half_move = 0.5 * params.discrete_move
        return jnp.where(
            jnp.abs(turn_deg) > half_turn,
            jnp.where(turn_deg > 0, 3, 1),
            jnp.where(move_units > half_move, 2, jnp.where(move_units < -half_move, 4, 0)),
        ).astype(jnp.int32)

    def is_valid(self, action):
        return (action >= 0) & (action <= self.num_actions - 1)

    def validate(self, action, params, batch=None, where="action"):
        top = self.num_actions - 1
        a = np.asarray(action)
        want = () if batch is None else (batch,)
        if a.shape != want and not (batch is None and a.shape == (1,)):
            raise ActionError(f"{where}: expected shape {want} for a discrete action, "
                              f"got {a.shape}")
        if a.dtype.kind not in "iu":
            if a.dtype.kind == "f" and np.isfinite(a).all() and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise ActionError(f"{where}: expected an integer action in [0, {top}], got "
                                  f"{a.tolist()} (dtype {a.dtype})")
        if np.any((a < 0) | (a > top)):
            raise ActionError(f"{where}: discrete actions must be in [0, {top}], "
                              f"got {a.tolist()}")
        return a.reshape(want).astype(np.int32)

    def sample(self, key, params):
        return jax.random.randint(key, (), 0, self.num_actions, dtype=jnp.int32)

    def space(self, params):
        from gymnasium import spaces

        return spaces.Discrete(self.num_actions)


def register_action_format(fmt: ActionFormat) -> ActionFormat:
    """Make ``SimParams(action=fmt.name)`` select ``fmt``."""
    if not isinstance(fmt, ActionFormat):
        raise TypeError("register_action_format needs an ActionFormat instance")
    return registry.register("action", fmt)


action_format = registry.action_format
