"""Exploration for unknown targets (``known_targets=False``, docs/scenarios.md).

A policy that reads only the observation does not know where it is in the world:
the relative observation holds no pose. So the exploration pattern is laid out in
the robot's own frame, from wherever it starts:

1. **Spin**: turn left in place for 1 1/4 turns (450 degrees), at the full turn
   rate (23 steps of 19.6 degrees with the default twist). The detector's range is
   unlimited and targets do not hide one another, so in an open world this one
   turn reveals every target; only walls can hide one.
2. **Sweep**: an expanding square spiral: drive straight ahead for a leg of
   ``LEG`` x (1 + k // 2) full drives (100, 100, 200, 200, 300, ... units with the
   default twist), then spin again (the extra quarter turn makes the spiral's
   corner), and so on. A leg that runs into the world's edge or a wall slides
   along it or stops there; the pattern goes on from wherever the robot is.

:func:`pattern` is the whole sequence as a table of twists, one row per
exploration step; a policy keeps its own count of exploration steps, and acts
``pattern(params)[count]`` while it explores. It explores while fewer than M
targets are known (M is in the observation) and its exploration steps are fewer
than ``EXPLORE_SHARE`` of the episode's budget B.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim.actions import action_format
from reload.sim.params import SimParams

SPIN_DEGREES = 450.0  # one turn to look all round, a quarter more to turn the spiral's corner
LEG = 5  # full drives in the first leg of the spiral
EXPLORE_SHARE = 0.5  # at most this share of the budget B is spent exploring


def _rates(params: SimParams) -> tuple[float, float]:
    """(units per full drive, degrees per full turn) of one step in the action format."""
    if action_format(params).discrete:
        return params.discrete_move, params.discrete_turn
    return params.linear_step, params.angular_step


def spin_steps(params: SimParams) -> int:
    """Steps of one spin (1 1/4 turns at the full turn rate)."""
    _, ang = _rates(params)
    return max(1, math.ceil(SPIN_DEGREES / max(ang, 1e-6)))


@functools.lru_cache(maxsize=16)
def _pattern(params: SimParams) -> np.ndarray:
    n = spin_steps(params)
    _, ang = _rates(params)
    w_spin = min(1.0, SPIN_DEGREES / n / max(ang, 1e-6)) if ang > 0 else 0.0
    rows: list[tuple[float, float]] = []
    k = 0
    while len(rows) < params.max_budget:
        rows += [(0.0, w_spin)] * n
        rows += [(1.0, 0.0)] * (LEG * (1 + k // 2))
        k += 1
    return np.asarray(rows[: params.max_budget], np.float32)


def pattern(params: SimParams) -> np.ndarray:
    """(max_budget, 2) the exploration's twists (v, w) in [-1, 1], step by step:
    spin, leg, spin, leg, ... (module docstring). With the discrete action format a
    full turn or drive is one discrete move, so the spin takes more steps."""
    canon = SimParams(max_budget=params.max_budget, action=params.action,
                      linear_step=params.linear_step, angular_step=params.angular_step,
                      discrete_move=params.discrete_move, discrete_turn=params.discrete_turn)
    return _pattern(canon)


def explore_twist(count: jax.Array, params: SimParams) -> tuple[jax.Array, jax.Array]:
    """The twist (v, w) of exploration step ``count`` (0-based)."""
    table = jnp.asarray(pattern(params))
    row = table[jnp.clip(count, 0, table.shape[0] - 1)]
    return row[0], row[1]


def still_exploring(num_known: jax.Array, num_targets: jax.Array, count: jax.Array,
                    initial_budget: jax.Array) -> jax.Array:
    """() bool: fewer than M targets known and fewer than ``EXPLORE_SHARE`` * B
    exploration steps taken."""
    return (num_known < num_targets) & (count < jnp.floor(EXPLORE_SHARE * initial_budget))
