"""The ``relative+counts+map`` observation: the rays observation plus the known
map (the world square and the walls, robot-centred, world axes), for planners.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim.observations.rays import RaysObservation

Array = jax.Array


class MapObservation(RaysObservation):
    """The rays observation plus the known map, for planners:
    ``[.., r_0..r_15, cos h, sin h, world (4), walls (4 W)]``. ``cos h, sin h``
    rotate body-frame offsets to world axes (``x_w = dx sin h + dy cos h``,
    ``y_w = -dx cos h + dy sin h``); the world square and each wall are
    ``[xmin, ymin, xmax, ymax]`` minus the robot's position, in world axes (so
    axis-aligned rectangles stay axis-aligned). Like the targets' positions, the
    map is known in advance; what is relative is the robot's pose. Size
    ``2 + 4T + 16 + 6 + 4 W``. Network features: those of the rays format (the
    map is for planners)."""

    name = "relative+counts+map"

    def size(self, params):
        return super().size(params) + 6 + 4 * params.num_walls

    def observe(self, state, params):
        rad = jnp.deg2rad(state.robot_heading)
        frame = jnp.stack([jnp.cos(rad), jnp.sin(rad)])
        p = jnp.tile(state.robot_pos, 2)
        world = jnp.asarray([0.0, 0.0, params.world_size, params.world_size]) - p
        walls = (state.walls - p[None, :]).reshape(-1)
        return jnp.concatenate([super().observe(state, params), frame, world,
                                walls]).astype(jnp.float32)

    def decode(self, obs, params):
        b = RaysObservation.size(self, params)
        w = params.num_walls
        return super().decode(obs, params)._replace(
            frame=obs[b : b + 2], world=obs[b + 2 : b + 6],
            walls=obs[b + 6 : b + 6 + 4 * w].reshape(w, 4))

    def bounds(self, params):
        low, high = super().bounds(params)
        n, s = 6 + 4 * params.num_walls, params.world_size
        return (np.concatenate([low, np.array([-1.0, -1.0], np.float32),
                                np.full(n - 2, -s, np.float32)]),
                np.concatenate([high, np.array([1.0, 1.0], np.float32),
                                np.full(n - 2, s, np.float32)]))

    def scale(self, params):
        n = 4 + 4 * params.num_walls
        return jnp.concatenate([super().scale(params), jnp.ones((2,)),
                                jnp.full((n,), float(params.world_size))])
