"""Egocentric map-image observations: ``observation="map"`` and ``"map+counts"``.

A top-down image of the world around the robot, rotated with its heading, so
that the robot sits at the image's centre and faces the image's top (its right
is the image's right). It is rasterised in pure JAX: every pixel centre is
placed in the world and tested against the targets' discs, the walls'
rectangles, the world's square and the field of view, all at once as arrays (no
loop over pixels), so it runs under ``jit`` and ``vmap`` like the rest of the
core. Edges are anti-aliased: a pixel's value is the fraction of a pixel-wide
band that a shape covers (``clip(0.5 - signed_distance / pixel, 0, 1)``), so a
target one pixel across never falls between pixel centres.

Layout. The observation is **one flat float32 vector**: the vector observation
of the format's base (``relative`` for ``map``, ``relative+counts`` for
``map+counts``), followed by the image in HWC order (row 0 = the image's top =
ahead of the robot)::

    [budget, M, dx.., dy.., H.. (, n..),  image (P, P, C) flattened]

The vector comes along so that everything that reads observations keeps
working: the baselines and the planner decode positions from it
(:meth:`MapObservation.decode` is the base format's), the reward wrapper reads
the budget, the harness and the trainers keep one flat array per env. A CNN
policy (``--algo ppo-cnn``, :class:`reload.policies.networks.CNNActorCritic`)
reads only the image and the first two numbers (budget and M), never the
positions. :meth:`MapObservation.image` cuts the image out; the Gymnasium
wrapper :class:`reload.envs.map_image.MapImage` turns the env's observations
into HWC images (uint8 or float) for libraries such as SB3's ``CnnPolicy``.

Channels (values in [0, 1]):

* ``edge``: walls and everything outside the world's square;
* ``targets``: the discs of the targets in use;
* ``entropy``: each target's disc times its mean entropy Hbar_m (1 while unseen,
  semantics §4);
* ``fov``: the field of view: pixels within ``fov``/2 of straight ahead, inside
  the world, with no wall between them and the robot (sight as in semantics §3).
  In the robot's frame the cone itself never moves; what changes is where the
  world's edge and the walls cut it;
* ``counts`` (``map+counts`` only): each target's disc times
  log(1 + n_m) / log(1 + max_budget), n_m its looks so far.

Size. 32 x 32 pixels by default, spanning ``2 * world_size`` units (the whole
world stays in the image wherever the robot is, up to the corners that a
rotation cuts off): 31 units a pixel, a target about 1.6 pixels across. A
64 x 64 image quadruples the CNN's work per step, which on the 2-core reference
machine leaves too few training steps in minutes (docs/map-observation.md).
Other sizes are a subclass or an instance away::

    register_observation_format(MapObservation(name="map64", pixels=64))
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core
from reload.sim.observations import RelativeCountsObservation, RelativeObservation

Array = jax.Array

CHANNELS = ("edge", "targets", "entropy", "fov")
COUNTS_CHANNELS = CHANNELS + ("counts",)


def pixel_offsets(pixels: int, half_extent: float) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame offsets ``(right, forward)`` of every pixel centre, each ``(P, P)``
    float32: row 0 is ahead (forward > 0), column 0 to the left (right < 0)."""
    res = 2.0 * half_extent / pixels
    c = (np.arange(pixels, dtype=np.float64) + 0.5) * res - half_extent
    right = np.broadcast_to(c[None, :], (pixels, pixels))
    forward = np.broadcast_to(-c[:, None], (pixels, pixels))
    return right.astype(np.float32), forward.astype(np.float32)


def _box_distance(px: Array, py: Array, lo_x, lo_y, hi_x, hi_y) -> Array:
    """Signed distance (positive outside) from points to axis-aligned rectangles
    (broadcasting): exact outside, the distance to the nearest side inside."""
    cx, cy = 0.5 * (lo_x + hi_x), 0.5 * (lo_y + hi_y)
    hx, hy = 0.5 * (hi_x - lo_x), 0.5 * (hi_y - lo_y)
    qx, qy = jnp.abs(px - cx) - hx, jnp.abs(py - cy) - hy
    outside = jnp.sqrt(jnp.maximum(qx, 0.0) ** 2 + jnp.maximum(qy, 0.0) ** 2)
    inside = jnp.minimum(jnp.maximum(qx, qy), 0.0)
    return outside + inside


class MapImage:
    """What both map formats share: the image's geometry and its rasterisation.
    Mixed in before a vector format (the base whose vector leads the layout)."""

    name = "map"
    pixels: int = 32
    #: units from the robot to the image's edge; None: ``params.world_size``
    half_extent: float | None = None
    channels: tuple[str, ...] = CHANNELS

    def __init__(self, name: str | None = None, pixels: int | None = None,
                 half_extent: float | None = None):
        if name is not None:
            self.name = name
        if pixels is not None:
            if isinstance(pixels, bool) or not isinstance(pixels, int) or not 4 <= pixels <= 256:
                raise ValueError(f"{type(self).__name__}: pixels={pixels!r} must be an "
                                 "integer in [4, 256]")
            self.pixels = pixels
        if half_extent is not None:
            if not (isinstance(half_extent, (int, float)) and math.isfinite(half_extent)
                    and half_extent > 0):
                raise ValueError(f"{type(self).__name__}: half_extent={half_extent!r} must "
                                 "be a finite number > 0 (world units)")
            self.half_extent = float(half_extent)

    # ----------------------------------------------------------- geometry
    def extent(self, params) -> float:
        """Units from the robot's centre to the image's edge."""
        return float(params.world_size if self.half_extent is None else self.half_extent)

    def resolution(self, params) -> float:
        """World units per pixel."""
        return 2.0 * self.extent(params) / self.pixels

    def image_shape(self, params=None) -> tuple[int, int, int]:
        """``(P, P, C)``: the image's HWC shape."""
        return (self.pixels, self.pixels, len(self.channels))

    def vector_size(self, params) -> int:
        """Numbers before the image: the base vector observation's (the format
        after :class:`MapImage` in the class's MRO)."""
        return super().size(params)

    def image(self, obs, params):
        """The image part of observation(s) ``(..., size)`` as ``(..., P, P, C)``
        (NumPy in, NumPy out; JAX in, JAX out)."""
        v = self.vector_size(params)
        return obs[..., v:].reshape(obs.shape[:-1] + self.image_shape(params))

    # ------------------------------------------------------------ render
    def render(self, state: core.SimState, params) -> Array:
        """The ``(P, P, C)`` float32 image of ``state``."""
        res = self.resolution(params)
        right, forward = (jnp.asarray(a) for a in pixel_offsets(self.pixels, self.extent(params)))
        rad = jnp.deg2rad(state.robot_heading)
        c, s = jnp.cos(rad), jnp.sin(rad)
        # body frame -> world: forward is (c, s), right is (s, -c) (core.body_frame_offsets)
        wx = state.robot_pos[0] + right * s + forward * c
        wy = state.robot_pos[1] - right * c + forward * s

        def cover(signed_distance):  # anti-aliased coverage of the shape's inside
            return jnp.clip(0.5 - signed_distance / res, 0.0, 1.0)

        size = params.world_size
        world = _box_distance(wx, wy, 0.0, 0.0, size, size)
        edge = cover(-world)
        walls = state.walls
        if walls.shape[0]:
            d = _box_distance(wx[..., None], wy[..., None], walls[:, 0], walls[:, 1],
                              walls[:, 2], walls[:, 3])
            edge = jnp.maximum(edge, cover(jnp.min(d, axis=-1)))

        mask = core.visible_mask(state, params)  # unknown targets are not drawn
        tx, ty = state.target_pos[:, 0], state.target_pos[:, 1]
        dist = jnp.sqrt((wx[..., None] - tx) ** 2 + (wy[..., None] - ty) ** 2)  # (P, P, T)
        disc = cover(dist - params.target_radius) * mask
        hbar = core.mean_entropy(state)
        chans = {"edge": edge, "targets": jnp.max(disc, axis=-1),
                 "entropy": jnp.max(disc * hbar, axis=-1)}
        if "counts" in self.channels:
            n = jnp.log1p(state.obs_count.astype(jnp.float32)) / math.log1p(params.max_budget)
            chans["counts"] = jnp.max(disc * n, axis=-1)

        half = 0.5 * math.radians(params.fov)
        in_cone = jnp.abs(jnp.arctan2(right, forward)) <= half
        fov = in_cone & (world <= 0.0)
        if walls.shape[0]:
            pts = jnp.stack([wx, wy], axis=-1).reshape(-1, 2)
            blocked = core.sight_blocked(state.robot_pos, pts, walls).reshape(wx.shape)
            inside = core.inside_walls(pts, walls, 0.0).reshape(wx.shape)
            fov = fov & ~blocked & ~inside
        chans["fov"] = fov.astype(jnp.float32)
        return jnp.stack([chans[k] for k in self.channels], axis=-1).astype(jnp.float32)

    # ------------------------------------------------- ObservationFormat
    def size(self, params):
        p, _, ch = self.image_shape(params)
        return self.vector_size(params) + p * p * ch

    def observe(self, state, params):
        vec = super().observe(state, params)
        return jnp.concatenate([vec, self.render(state, params).reshape(-1)])

    def bounds(self, params):
        low, high = super().bounds(params)
        n = self.size(params) - low.shape[0]
        return (np.concatenate([low, np.zeros(n, np.float32)]),
                np.concatenate([high, np.ones(n, np.float32)]))

    def scale(self, params):
        n = self.size(params) - self.vector_size(params)
        return jnp.concatenate([super().scale(params), jnp.ones((n,), jnp.float32)])


class MapObservation(MapImage, RelativeObservation):
    """``observation="map"``: the relative vector, then a 32 x 32 x 4 egocentric
    image (channels edge, targets, entropy, fov). See the module docstring."""

    name = "map"
    channels = CHANNELS


class MapCountsObservation(MapImage, RelativeCountsObservation):
    """``observation="map+counts"``: the relative+counts vector, then a 32 x 32 x 5
    egocentric image (channels edge, targets, entropy, fov, counts)."""

    name = "map+counts"
    channels = COUNTS_CHANNELS


def is_map(fmt) -> bool:
    """Whether an observation format carries a map image (:class:`MapImage`)."""
    return isinstance(fmt, MapImage)
