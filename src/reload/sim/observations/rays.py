"""Range readings: :func:`ray_ranges` (the slab method) and the
``relative+counts+rays`` observation, relative+counts plus 16 distances to the
nearest wall or world edge.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim.observations.vector import RelativeCountsObservation

if TYPE_CHECKING:
    from reload.sim.params import SimParams

Array = jax.Array

#: Body-frame directions of the range readings: K evenly spaced rays, the first
#: straight ahead, counter-clockwise (degrees off the heading).
NUM_RAYS = 16

_COUNTS = RelativeCountsObservation()  # the part of the vector before the rays


def ray_angles(num_rays: int = NUM_RAYS) -> np.ndarray:
    """Directions of the rays, degrees counter-clockwise off the heading (float32)."""
    return (np.arange(num_rays) * (360.0 / num_rays)).astype(np.float32)


def ray_ranges(pos: Array, heading: Array, walls: Array, params: SimParams,
               num_rays: int = NUM_RAYS) -> Array:
    """(K,) distance from the robot's centre ``pos`` to the nearest wall face or
    world edge along each ray of :func:`ray_angles` (0 when the centre is inside
    a wall). Pure JAX, the slab method: O(K (W + 1)) work."""
    rad = jnp.deg2rad(heading + jnp.asarray(ray_angles(num_rays)))
    d = jnp.stack([jnp.cos(rad), jnp.sin(rad)], axis=-1)  # (K, 2)
    tiny = 1e-9
    safe = jnp.where(jnp.abs(d) < tiny, jnp.where(d < 0, -tiny, tiny), d)
    inv = 1.0 / safe
    # the world's edge, from inside: the first exit through x or y
    far = jnp.where(safe > 0, params.world_size - pos, -pos) * inv  # (K, 2), >= 0
    rng = jnp.min(jnp.maximum(far, 0.0), axis=-1)
    if walls.shape[0]:
        lo = (walls[None, :, 0:2] - pos) * inv[:, None, :]  # (K, W, 2)
        hi = (walls[None, :, 2:4] - pos) * inv[:, None, :]
        t_in = jnp.max(jnp.minimum(lo, hi), axis=-1)  # (K, W)
        t_out = jnp.min(jnp.maximum(lo, hi), axis=-1)
        hit = (t_in <= t_out) & (t_out >= 0.0)
        t_hit = jnp.where(hit, jnp.maximum(t_in, 0.0), jnp.inf)
        rng = jnp.minimum(rng, jnp.min(t_hit, axis=-1))
    return rng.astype(jnp.float32)


class RaysObservation(RelativeCountsObservation):
    """The relative+counts observation plus ``NUM_RAYS`` = 16 range readings:
    ``[budget, M, dx.., dy.., H.., n.., r_0..r_15]``, r_k the distance from the
    robot's centre to the nearest wall face or world edge along the body-frame
    direction k * 22.5 degrees counter-clockwise off the heading
    (:func:`ray_ranges`; a robot touching a wall reads ``robot_radius`` there).
    Its size does not depend on ``num_walls``, so one network acts with any
    number of walls. Scale and bounds: the world's diagonal. Network features:
    those of relative+counts, then the rays over the diagonal."""

    name = "relative+counts+rays"
    num_rays = NUM_RAYS

    def _base(self, params):
        return _COUNTS.size(params)

    def size(self, params):
        return self._base(params) + self.num_rays

    def observe(self, state, params):
        rays = ray_ranges(state.robot_pos, state.robot_heading, state.walls, params,
                          self.num_rays)
        return jnp.concatenate([_COUNTS.observe(state, params), rays])

    def decode(self, obs, params):
        b = self._base(params)
        return _COUNTS.decode(obs[:b], params)._replace(rays=obs[b : b + self.num_rays])

    def bounds(self, params):
        low, high = _COUNTS.bounds(params)
        k = self.num_rays
        return (np.concatenate([low, np.zeros(k, np.float32)]),
                np.concatenate([high, np.full(k, params.diagonal, np.float32)]))

    def scale(self, params):
        return jnp.concatenate([_COUNTS.scale(params),
                                jnp.full((self.num_rays,), float(params.diagonal))])
