"""The thesis's vector observations: ``relative`` (body-frame offsets, semantics
section 5), ``absolute`` (the world-frame ablation) and ``relative+counts`` (plus
each target's number of looks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core
from reload.sim.observations.base import ObservationFormat, ObsView, known_slots

if TYPE_CHECKING:
    from reload.sim.core import SimState
    from reload.sim.params import SimParams

Array = jax.Array


def head_mask_entropy(state: SimState, params: SimParams) -> tuple[Array, Array, Array]:
    """What both built-in layouts share: ``[budget, M]``, the slot mask (float) and
    the mean entropies (0 in unused slots, and in the slots of targets not yet known
    when ``known_targets=False``: those read exactly as unused slots)."""
    mask = core.visible_mask(state, params).astype(jnp.float32)
    hbar = core.mean_entropy(state) * mask
    head = jnp.stack([state.budget, state.num_targets]).astype(jnp.float32)
    return head, mask, hbar


class RelativeObservation(ObservationFormat):
    """``[budget, M, dx_0..dx_{T-1}, dy_0..dy_{T-1}, H_0..H_{T-1}]``: body-frame target
    offsets (x to the right, y forward) and mean entropies; slots beyond M are
    zeros; raw units, as in the thesis (semantics §5).

    Network features (:mod:`reload.policies.features`): ``"polar"`` adds, per
    slot, the distance / diagonal, the cosine and sine of the bearing off the
    heading and whether the target is in the FOV; ``"near"`` adds also
    exp(-d / 25), tanh(dx / 25), tanh(dy / 25) (fine resolution close to a
    target). Every extra number is a fixed function of the
    observation itself, 0 in unused slots."""

    name = "relative"

    def size(self, params):
        return 2 + 3 * params.max_targets

    def observe(self, state, params):
        head, mask, hbar = head_mask_entropy(state, params)
        off = core.body_frame_offsets(state) * mask[:, None]
        return jnp.concatenate([head, off[:, 0], off[:, 1], hbar]).astype(jnp.float32)

    def decode(self, obs, params):
        t = params.max_targets
        dx, dy, h = obs[2 : 2 + t], obs[2 + t : 2 + 2 * t], obs[2 + 2 * t : 2 + 3 * t]
        mask = known_slots(jnp.arange(t) < obs[1], dx, dy, h, params)
        return ObsView(obs[0], obs[1], dx, dy, h, mask)

    def bounds(self, params):
        t, d = params.max_targets, params.diagonal
        low = np.concatenate([[0.0, 0.0], np.full(2 * t, -d), np.zeros(t)]).astype(np.float32)
        high = np.concatenate(
            [[params.max_budget, params.max_targets], np.full(2 * t, d), np.ones(t)]
        ).astype(np.float32)
        return low, high

    def scale(self, params):
        t = params.max_targets
        d = [params.diagonal] * t
        scale = [float(params.max_budget), float(params.max_targets)] + d + d + [1.0] * t
        return jnp.asarray(scale, jnp.float32)


class AbsoluteObservation(ObservationFormat):
    """``[budget, M, x, y, heading, tx_0.., ty_0.., H_0..]``: the world-frame pose and
    target positions, the thesis's ablation (semantics §5). Raw features only."""

    name = "absolute"

    def size(self, params):
        return 5 + 3 * params.max_targets

    def observe(self, state, params):
        head, mask, hbar = head_mask_entropy(state, params)
        pos = state.target_pos * mask[:, None]
        robot = jnp.concatenate([state.robot_pos, state.robot_heading[None]])
        return jnp.concatenate([head, robot, pos[:, 0], pos[:, 1], hbar]).astype(jnp.float32)

    def decode(self, obs, params):
        t = params.max_targets
        x, y, heading = obs[2], obs[3], obs[4]
        tx, ty, h = obs[5 : 5 + t], obs[5 + t : 5 + 2 * t], obs[5 + 2 * t : 5 + 3 * t]
        mask = known_slots(jnp.arange(t) < obs[1], tx, ty, h, params)
        rad = jnp.deg2rad(heading)
        ddx, ddy = tx - x, ty - y
        dx = jnp.where(mask, ddx * jnp.sin(rad) - ddy * jnp.cos(rad), 0.0)
        dy = jnp.where(mask, ddx * jnp.cos(rad) + ddy * jnp.sin(rad), 0.0)
        return ObsView(obs[0], obs[1], dx, dy, h, mask)

    def bounds(self, params):
        t, w = params.max_targets, params.world_size
        low = np.zeros(5 + 3 * t, np.float32)
        high = np.concatenate(
            [[params.max_budget, params.max_targets, w, w, 360.0], np.full(2 * t, w), np.ones(t)]
        ).astype(np.float32)
        return low, high

    def scale(self, params):
        t, w = params.max_targets, params.world_size
        scale = ([float(params.max_budget), float(params.max_targets), w, w, 360.0]
                 + [w] * t + [w] * t + [1.0] * t)
        return jnp.asarray(scale, jnp.float32)


class RelativeCountsObservation(RelativeObservation):
    """The relative observation plus each target's number of looks so far:
    ``[budget, M, dx.., dy.., H.., n_0..n_{T-1}]`` (0 in unused slots).

    With the counts the reward's dynamics are known from the observation: a look
    of entropy h moves Hbar_m to (n_m Hbar_m + h) / (n_m + 1), so what a look is
    worth no longer depends on a history the observation forgets. (The targets'
    facings stay hidden; the looks' entropies reveal them only over time.)
    Network features (:mod:`reload.policies.features`) as the relative format's,
    the counts scaled by max_budget."""

    name = "relative+counts"

    def size(self, params):
        return super().size(params) + params.max_targets

    def observe(self, state, params):
        mask = core.visible_mask(state, params)
        counts = jnp.where(mask, state.obs_count, 0).astype(jnp.float32)
        return jnp.concatenate([super().observe(state, params), counts])

    def decode(self, obs, params):
        t = params.max_targets
        return super().decode(obs, params)._replace(count=obs[2 + 3 * t : 2 + 4 * t])

    def bounds(self, params):
        low, high = super().bounds(params)
        t = params.max_targets
        return (np.concatenate([low, np.zeros(t, np.float32)]),
                np.concatenate([high, np.full(t, params.max_budget, np.float32)]))

    def scale(self, params):
        return jnp.concatenate([super().scale(params),
                                jnp.full((params.max_targets,), float(params.max_budget))])

