"""The planner's tables and geometry: the detector's expected entropy of a look
(E[H] by distance and viewing angle), the visiting orders searched, their
interpolation, and the robot's motion in the body frame.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core
from reload.sim.actions import action_format
from reload.sim.params import SimParams

D_STEP = 2.0  # distance resolution of the entropy table (world units)
A_STEP = 5.0  # viewing-angle resolution (degrees)
FOV_MARGIN = 0.5  # degrees: margin on the FOV edge for looks a move may make by accident
FOV_SURE = 0.01  # degrees: inside the edge by this much, a predicted look is certain
FACING_BINS = 24  # hypotheses of a target's facing direction (15 degrees apart)
# value-iteration grid of the approach table: distance to the target (denser
# near it), the robot's position angle around it (relative to the facing), and
# the target's bearing from the robot's heading
R_GRID = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 18.0,
                   22.0, 26.0, 30.0, 35.0, 40.0, 50.0, 60.0, 70.0, 85.0, 100.0, 120.0, 150.0,
                   200.0], np.float32)
PHI_STEP = 10.0
PSI_STEP = 5.0


class PlanConfig(NamedTuple):
    """Tunable constants of the planner (all static)."""

    look_weight: float = 60.0  # steps one unit of a first look's entropy is worth
    later_margin: float = 2.0  # steps added to the table's cost of putting a look off
    dwell_guess: float = 3.0  # close looks a visit is expected to make
    close_dist: float = 25.0  # a look from within this distance is a visit
    endgame_weight: float = 1.0  # value of one step nearer a target worth revisiting
    stall_steps: int = 2  # steps without progress before looks stop counting against moves
    give_up_steps: int = 12  # steps without progress before the goal is given up
    learn_facing: bool = True  # planner: infer facings from the entropies seen
    entropy_noise: float = 0.12  # std of one look's entropy about its mean
    turn_grid: int = 21  # turn candidates in [-A, A]
    drive_grid: int = 9  # drive candidates in [0, L]
    back_drive: bool = True  # also consider a short drive backwards


class Tables(NamedTuple):
    h_dist: np.ndarray  # (Nd,) E[H] at distance d, viewing angle uniform on [0, 180]
    h_da: np.ndarray  # (Nd, Na) E[H] at distance d and viewing angle alpha
    perms: np.ndarray  # (P, T) int32 visiting orders


# ------------------------------------------------------------------ models ---
def _split_entropy(num_classes: int) -> float:
    """E[-sum s_i ln s_i] for the false classes' shares s (N - 1 iid uniforms,
    normalised). A fixed-seed Monte Carlo average: no closed form we know of."""
    if num_classes <= 2:
        return 0.0
    rng = np.random.default_rng(12345)
    u = rng.uniform(size=(200_000, num_classes - 1))
    s = u / u.sum(axis=1, keepdims=True)
    return float(np.mean(-np.sum(s * np.log(s), axis=1)))


def expected_entropy_of_confidence(c: np.ndarray, params: SimParams) -> np.ndarray:
    """E[H] of one observation whose noiseless true-class confidence is ``c``.

    H = [-c ln c - (1-c) ln(1-c) + (1-c) H_split] / ln N with c the noisy,
    clipped confidence; averaged over the noise on a dense grid."""
    c = np.asarray(c, np.float64)
    hs = _split_entropy(params.num_classes)
    z = np.linspace(-6.0, 6.0, 481)
    w = np.exp(-0.5 * z**2)
    w /= w.sum()
    cn = np.clip(c[..., None] + params.noise_std * z, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(cn > 0, -cn * np.log(np.where(cn > 0, cn, 1.0)), 0.0)
        b = np.where(cn < 1, -(1 - cn) * np.log(np.where(cn < 1, 1 - cn, 1.0)), 0.0)
    h = (a + b + (1 - cn) * hs) / math.log(params.num_classes)
    return np.sum(h * w, axis=-1)


@functools.lru_cache(maxsize=16)
def entropy_tables(params: SimParams) -> Tables:
    wsum = params.distance_weight + params.orientation_weight
    d = np.arange(0.0, params.diagonal + 2 * D_STEP, D_STEP)
    a = np.arange(0.0, 180.0 + A_STEP, A_STEP)
    dist_f = np.exp(-params.distance_falloff * d / params.diagonal)
    c = (params.distance_weight * dist_f[:, None]
         + params.orientation_weight * (1.0 - a[None, :] / 180.0)) / wsum
    h_da = expected_entropy_of_confidence(c, params)
    # alpha uniform on [0, 180]: trapezoid average over the angle grid
    wa = np.ones_like(a)
    wa[0] = wa[-1] = 0.5
    h_dist = (h_da * wa).sum(axis=1) / wa.sum()
    return Tables(h_dist.astype(np.float32), h_da.astype(np.float32),
                  permutations(params.max_targets))


EXACT_ORDER_LIMIT = 7  # up to 7 slots (5040 orders) the order search is exact
MAX_PREFIXES = 720  # beyond, the search enumerates at most this many order prefixes


@functools.lru_cache(maxsize=8)
def permutations(n: int) -> np.ndarray:
    """The visiting orders :func:`plan_order` searches for ``n`` target slots.

    Up to 7 slots: all ``n!`` orders, shape (n!, n), an exact search. Beyond,
    all ordered prefixes of the longest length L with ``n! / (n - L)! <= 720``
    (L = 3 for 8 to 10 slots), shape (P, L); :func:`plan_order` completes each
    prefix by always driving to the quickest-reached target left. Enumerating
    every order would cost 10! = 3.6 M orders at 10 targets (the planner
    searches at every step), and the first visits are the ones the decision
    acts on."""
    if n <= EXACT_ORDER_LIMIT:
        return np.asarray(list(itertools.permutations(range(n))), np.int32)
    length, count = 0, 1
    while length < n and count * (n - length) <= MAX_PREFIXES:
        count *= n - length
        length += 1
    return np.asarray(list(itertools.permutations(range(n), max(length, 1))), np.int32)


def lookup_dist(table: np.ndarray, d: jax.Array) -> jax.Array:
    """Linear interpolation of a (Nd,) table at distances ``d``."""
    x = jnp.clip(d / D_STEP, 0.0, table.shape[0] - 1.001)
    i = jnp.floor(x).astype(jnp.int32)
    f = x - i
    t = jnp.asarray(table)
    return t[i] * (1 - f) + t[i + 1] * f


def lookup_da(table: np.ndarray, d: jax.Array, alpha: jax.Array) -> jax.Array:
    """Bilinear interpolation of a (Nd, Na) table."""
    x = jnp.clip(d / D_STEP, 0.0, table.shape[0] - 1.001)
    y = jnp.clip(alpha / A_STEP, 0.0, table.shape[1] - 1.001)
    i, j = jnp.floor(x).astype(jnp.int32), jnp.floor(y).astype(jnp.int32)
    fx, fy = x - i, y - j
    t = jnp.asarray(table)
    return ((t[i, j] * (1 - fy) + t[i, j + 1] * fy) * (1 - fx)
            + (t[i + 1, j] * (1 - fy) + t[i + 1, j + 1] * fy) * fx)


def wrap(deg: jax.Array) -> jax.Array:
    return core.wrap_angle(deg)  # vectorised mod (docs/speed.md, numerics 2)


def contact(params: SimParams) -> float:
    """The closest a robot's centre comes to a target's: robot_radius + target_radius
    with ``solid_targets`` (docs/scenarios.md), else 0."""
    return params.robot_radius + params.target_radius if params.solid_targets else 0.0


def near_index(params: SimParams) -> int:
    """Index, in the entropy tables, of a close look: from 2 units beyond contact."""
    return int(round((2.0 + contact(params)) / D_STEP))


def push_out(qx, qy, mask, params: SimParams):
    """Body-frame offsets ``(qx, qy)`` (..., T) of the targets after the simulator
    pushes the robot out of every solid target it overlaps (radially, to
    :func:`contact`; the pushes of several overlapped targets are summed)."""
    r = contact(params)
    qd = jnp.sqrt(qx**2 + qy**2)
    push = jnp.where((qd < r) & mask, (r - qd) / jnp.maximum(qd, 1e-6), 0.0)
    sx = jnp.sum(push * qx, axis=-1, keepdims=True)
    sy = jnp.sum(push * qy, axis=-1, keepdims=True)
    return qx + sx, qy + sy


def psi(x: jax.Array, y: jax.Array) -> jax.Array:
    """Angle (deg, counter-clockwise) of a body-frame vector from the forward axis."""
    return jnp.rad2deg(core.arctan2(-x, y))


def motion(params: SimParams) -> tuple[float, float]:
    if action_format(params).discrete:
        return params.discrete_move, params.discrete_turn
    return params.linear_step, params.angular_step


def drive_then_turn(dx, dy, s, tau):
    """Body-frame offsets of points ``(dx, dy)`` after driving ``s`` along the
    heading and then turning ``tau`` degrees left (the simulator's order,
    docs/semantics.md section 2). Broadcasts."""
    rad = jnp.deg2rad(tau)
    c, sn = jnp.cos(rad), jnp.sin(rad)
    qy = dy - s
    return dx * c + qy * sn, -dx * sn + qy * c
