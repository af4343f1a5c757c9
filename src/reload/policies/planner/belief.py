"""The planner's memory between steps: looks counted, targets visited, and the
posterior over each target's facing from the entropies observed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.policies.planner.tables import (
    FACING_BINS,
    FOV_MARGIN,
    PlanConfig,
    contact,
    entropy_tables,
    lookup_da,
    psi,
    wrap,
)
from reload.sim import core
from reload.sim.params import SimParams


class PlanCarry(NamedTuple):
    started: jax.Array  # () bool: an observation has been sensed since reset
    goal: jax.Array  # () int32, -1 = none
    visited: jax.Array  # (T,) bool: looked at from close range (or given up)
    count: jax.Array  # (T,) int32: looks so far
    prev_entropy: jax.Array  # (T,) Hbar at the previous step
    heading: jax.Array  # () the robot's heading relative to its first one (sum of turns)
    facing_ll: jax.Array  # (T, K) log-likelihood of each facing hypothesis, per target
    best_cost: jax.Array  # () lowest goal cost reached since the goal was chosen
    stall: jax.Array  # () int32 steps without lowering it


def init_carry(params: SimParams) -> PlanCarry:
    t = params.max_targets
    return PlanCarry(jnp.array(False), jnp.array(-1, jnp.int32), jnp.zeros((t,), bool),
                     jnp.zeros((t,), jnp.int32), jnp.ones((t,), jnp.float32),
                     jnp.zeros((), jnp.float32), jnp.zeros((t, FACING_BINS), jnp.float32),
                     jnp.array(jnp.inf, jnp.float32), jnp.zeros((), jnp.int32))


def hypotheses() -> jax.Array:
    """The facing directions considered, degrees in the planner's heading frame."""
    return jnp.arange(FACING_BINS, dtype=jnp.float32) * (360.0 / FACING_BINS)


class Memory(NamedTuple):
    count: jax.Array  # (T,) looks so far
    visited: jax.Array  # (T,) bool
    facing_w: jax.Array  # (T, K) posterior over the facing hypotheses
    facing_ll: jax.Array  # (T, K) its log form (carried)


def update_memory(o, carry: PlanCarry, params: SimParams, cfg: PlanConfig, learn: bool,
                  facing=None) -> Memory:
    """What the last step observed, and what that says about the facings.

    A target was observed when its Hbar changed, or when it lies clearly inside
    the FOV (Hbar may not change when the new entropy equals the mean). The
    entropy of its newest look is (n+1) Hbar_new - n Hbar_old, and its expected
    value E[H](d, alpha) depends on the viewing angle, hence on the facing:
    each look adds a Gaussian log-likelihood (std ``entropy_noise``) to each of
    the ``FACING_BINS`` hypotheses. The oracle passes the true ``facing``."""
    tab = entropy_tables(params)
    mask, dist = o.mask, o.distance
    hbar = jnp.where(mask, o.entropy, 1.0)
    changed = hbar != carry.prev_entropy
    if params.num_walls:
        seen = changed
    else:
        clear = ((jnp.abs(o.heading_error) <= 0.5 * params.fov - FOV_MARGIN)
                 & (dist > 2.0 * params.under_robot_eps))
        seen = changed | clear
    seen = seen & mask & carry.started
    count = carry.count + seen.astype(jnp.int32)
    visited = carry.visited | (seen & (dist <= cfg.close_dist + contact(params)))
    hyp = hypotheses()
    facing_ll = carry.facing_ll
    if learn:
        n_old = carry.count.astype(jnp.float32)
        h_last = (n_old + 1.0) * hbar - n_old * carry.prev_entropy
        from_t = carry.heading + psi(-o.dx, -o.dy)  # direction target -> robot
        a_h = jnp.abs(wrap(from_t[:, None] - hyp[None, :]))  # (T, K)
        pred = lookup_da(tab.h_da, jnp.broadcast_to(dist[:, None], a_h.shape), a_h)
        ll = -0.5 * ((h_last[:, None] - pred) / cfg.entropy_noise) ** 2
        facing_ll = facing_ll + jnp.where(seen[:, None], ll, 0.0)
    if facing is not None:  # the oracle: all weight on the true facing
        true = core.mod360(carry.heading + facing)
        near = jnp.abs(wrap(true[:, None] - hyp[None, :]))
        w = jax.nn.one_hot(jnp.argmin(near, axis=1), FACING_BINS)
        return Memory(count, visited, w, facing_ll)
    return Memory(count, visited, jax.nn.softmax(facing_ll, axis=-1), facing_ll)
