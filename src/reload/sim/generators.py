"""World generators: how an episode's world is drawn, as parts.

A :class:`Generator` turns a reset's uniforms into the first
:class:`~reload.sim.core.SimState` of an episode: the number of targets M, the
budget B, the walls, the targets and the robot's pose. ``SimParams.generator``
names the one :func:`reload.sim.core.reset` uses; the default, ``"uniform"``,
is the thesis's (:class:`UniformGenerator`). A scenario file or a curriculum is
a new subclass registered with :func:`register_generator`, not an edit of the
core. Parts are stateless and looked up by name at trace time, so
``SimParams`` stays static under ``jit``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from reload.sim import core, registry
from reload.sim.params import SimParams

Array = jax.Array
SPAWN_TRIES = 16


class Generator:
    """Base class of world generators. Subclasses set ``name`` and implement
    :meth:`draws` and :meth:`generate`."""

    name: str = ""

    def draws(self, params: SimParams) -> dict[str, tuple[int, ...]]:
        """The uniforms a reset needs, by name and shape (drawn in one RNG call)."""
        raise NotImplementedError

    def num_draws(self, params: SimParams) -> int:
        return sum(core.prod(s) for s in self.draws(params).values())

    def generate(self, u: dict[str, Array], params: SimParams) -> core.SimState:
        """The episode's first state from the named uniforms of :meth:`draws`."""
        raise NotImplementedError


def draw_count(u: Array, maximum: int, minimum: int = 1) -> Array:
    """minimum + round((maximum - minimum) * U), U ~ Uniform(0, 1) (semantics §1: the
    thesis's minimum is 1)."""
    return (minimum + jnp.round((maximum - minimum) * u)).astype(jnp.int32)


def spawn_points(u: Array, walls: Array, params: SimParams) -> Array:
    """Points uniform in [lo, hi]^2 from uniforms ``u`` of shape (n, tries, 2):
    each point takes its first try that lands clear of the walls (the first try
    when there are no walls, or when every try fails)."""
    pts = params.lo + (params.hi - params.lo) * u
    if walls.shape[0] == 0:
        return pts[:, 0]
    bad = core.inside_walls(pts, walls, params.robot_radius)  # (n, tries)
    first_ok = jnp.argmin(bad, axis=1)  # first False
    return jnp.take_along_axis(pts, first_ok[:, None, None], axis=1)[:, 0]


def spawn_robot_clear(u: Array, walls: Array, target_pos: Array, mask: Array,
                      params: SimParams) -> Array:
    """The robot's start with solid targets: the first of the tries ``u`` (shape
    (tries, 2)) that lands clear of the walls and at least ``robot_radius +
    target_radius`` from every target in use (``mask``); the last try if none does."""
    pts = params.lo + (params.hi - params.lo) * u
    gap = jnp.sqrt(jnp.sum((pts[:, None, :] - target_pos[None]) ** 2, axis=-1))  # (tries, T)
    bad = jnp.any(mask[None] & (gap < params.robot_radius + params.target_radius), axis=-1)
    if walls.shape[0]:
        bad = bad | core.inside_walls(pts, walls, params.robot_radius)
    first_ok = jnp.where(jnp.all(bad), pts.shape[0] - 1, jnp.argmin(bad))
    return pts[first_ok]


class UniformGenerator(Generator):
    """The thesis's worlds (semantics §1): M and B uniform in min_targets..max_targets and
    min_budget..max_budget (1..5 and 1..400 by default), targets and the robot uniform
    in the world with uniform headings and classes; with ``num_walls`` walls of uniform
    size and place, targets and robot drawn clear of them (up to 16 tries each; the last
    try is kept if all fail). With ``solid_targets`` the robot is also drawn clear of
    the targets in use (:func:`spawn_robot_clear`, 16 tries)."""

    name = "uniform"

    def draws(self, params):
        t, w = params.max_targets, params.num_walls
        tries = SPAWN_TRIES if w else 1
        robot_tries = SPAWN_TRIES if (w or params.solid_targets) else 1
        return {
            "wall_size": (w, 2), "wall_corner": (w, 2), "robot_pos": (1, robot_tries, 2),
            "robot_heading": (), "target_pos": (t, tries, 2), "target_heading": (t,),
            "target_class": (t,), "num_targets": (), "budget": (),
        }

    def generate(self, u, params):
        t = params.max_targets
        if params.num_walls:
            size = (params.wall_min_size
                    + (params.wall_max_size - params.wall_min_size) * u["wall_size"])
            corner = u["wall_corner"] * (params.world_size - size)
            walls = jnp.concatenate([corner, corner + size], axis=-1)
        else:
            walls = jnp.zeros((0, 4), jnp.float32)
        budget = draw_count(u["budget"], params.max_budget, params.min_budget)
        target_pos = spawn_points(u["target_pos"], walls, params)
        num_targets = draw_count(u["num_targets"], params.max_targets, params.min_targets)
        if params.solid_targets:
            robot_pos = spawn_robot_clear(u["robot_pos"][0], walls, target_pos,
                                          jnp.arange(t) < num_targets, params)
        else:
            robot_pos = spawn_points(u["robot_pos"], walls, params)[0]
        return core.SimState(
            robot_pos=robot_pos,
            robot_heading=360.0 * u["robot_heading"],
            target_pos=target_pos,
            target_heading=360.0 * u["target_heading"],
            target_class=jnp.minimum(
                jnp.floor(u["target_class"] * params.num_classes), params.num_classes - 1
            ).astype(jnp.int32),
            num_targets=num_targets,
            budget=budget,
            initial_budget=budget,
            entropy_sum=jnp.zeros((t,), jnp.float32),
            obs_count=jnp.zeros((t,), jnp.int32),
            prob_sum=jnp.zeros((t, params.num_classes), jnp.float32),
            walls=walls,
            time=jnp.zeros((), jnp.int32),
            episode_return=jnp.zeros((), jnp.float32),
        )


def register_generator(generator: Generator) -> Generator:
    """Make ``SimParams(generator=generator.name)`` select ``generator``."""
    if not isinstance(generator, Generator):
        raise TypeError("register_generator needs a Generator instance")
    return registry.register("generator", generator)


generator_of = registry.generator_of
