"""What every observation format is: :class:`ObservationFormat` (the base class a
format implements), :class:`ObsView` (an observation decoded), and registration
by name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import registry

if TYPE_CHECKING:
    from reload.sim.core import SimState
    from reload.sim.params import SimParams

Array = jax.Array


class ObsView(NamedTuple):
    """The observation decoded, whatever its format (docs/semantics.md section 5), for one env."""

    budget: Array  # () remaining steps
    num_targets: Array  # () M
    dx: Array  # (T,) body-frame offset, to the right
    dy: Array  # (T,) body-frame offset, forward
    entropy: Array  # (T,) Hbar_m (0 in unused slots)
    mask: Array  # (T,) bool, slot in use
    count: Array | None = None  # (T,) looks n_m so far, where the format holds them
    rays: Array | None = None  # (K,) range to the nearest wall or world edge, per ray
    frame: Array | None = None  # (2,) cos and sin of the heading (map formats)
    world: Array | None = None  # (4,) the world square [xmin, ymin, xmax, ymax], robot-centred
    walls: Array | None = None  # (W, 4) the walls, robot-centred, world axes (map formats)

    @property
    def distance(self) -> Array:
        return jnp.sqrt(self.dx**2 + self.dy**2)

    @property
    def heading_error(self) -> Array:
        """Bearing to each target minus the heading, degrees in (-180, 180]
        (positive = to the left, counter-clockwise)."""
        return jnp.rad2deg(jnp.arctan2(-self.dx, self.dy))


class ObservationFormat:
    """Base class of observation formats. Subclasses set ``name`` and implement
    ``size``, ``observe``, ``decode``, ``bounds`` and ``scale``. (What a network
    reads of an observation, its features, is :mod:`reload.policies.features`.)"""

    name: str = ""

    def size(self, params: SimParams) -> int:
        raise NotImplementedError

    def observe(self, state: SimState, params: SimParams) -> Array:
        """The observation vector of ``state`` (float32, shape ``(size,)``)."""
        raise NotImplementedError

    def decode(self, obs: Array, params: SimParams) -> ObsView:
        """One observation vector as an :class:`ObsView` (body-frame offsets)."""
        raise NotImplementedError

    def budget(self, obs: Any) -> Any:
        """The remaining budget held by an observation (NumPy or JAX)."""
        return obs[..., 0]

    def bounds(self, params: SimParams) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 arrays of the Gymnasium ``Box``."""
        raise NotImplementedError

    def space(self, params: SimParams):
        """The Gymnasium observation space."""
        from gymnasium import spaces

        low, high = self.bounds(params)
        return spaces.Box(low, high, dtype=np.float32)

    def scale(self, params: SimParams) -> Array:
        """The fixed per-component divisor of the network input (float32, ``(size,)``)."""
        raise NotImplementedError

    def normalize(self, obs: Array, params: SimParams) -> Array:
        """Raw observation(s) ``(..., size)`` -> the scaled network input."""
        return obs / self.scale(params)


def known_slots(mask: Array, a: Array, b: Array, h: Array, params: SimParams) -> Array:
    """The decoded slot mask: ``mask`` (slot < M) and, with ``known_targets=False``,
    only the slots that hold something: an unknown target's slot is all zeros, as an
    unused slot is (a known target reads as unknown only if its offset (or world
    position) and its mean entropy are all exactly 0, a target with nothing left to
    gain)."""
    if params.known_targets:
        return mask
    return mask & ((a != 0) | (b != 0) | (h != 0))


def register_observation_format(fmt: ObservationFormat) -> ObservationFormat:
    """Make ``SimParams(observation=fmt.name)`` select ``fmt``."""
    if not isinstance(fmt, ObservationFormat):
        raise TypeError("register_observation_format needs an ObservationFormat instance")
    return registry.register("observation", fmt)


observation_format = registry.observation_format
