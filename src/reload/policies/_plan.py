"""The information-aware planner's machinery (pure JAX at act time).

Shared by :mod:`reload.policies.planner` (observation only) and
:mod:`reload.policies.oracle` (told the targets' true facings). Its parts:

* :func:`entropy_tables`: the detector's expected entropy E[H](d, alpha) of one
  look at distance d and viewing angle alpha (docs/semantics.md section 3),
  from the detector's definition: quadrature over the Gaussian noise, the false
  classes' split entropy by a fixed-seed Monte Carlo average.
* :func:`approach_table`: the cost, in steps, of getting a first good look at
  a target from any pose near it, by value iteration over the robot's exact
  kinematics (drive along the heading, then turn). It is computed once per
  :class:`SimParams` in the target's frame with its facing along +x; a facing
  hypothesis is a rotation of that frame.
* :func:`plan_order`: the visiting order of the targets not yet looked at from
  close range (exact search over all permutations up to 7 targets; beyond,
  over order prefixes completed greedily).
* :func:`decide`: one step, in named stages: :func:`update_memory` (what the
  last step observed, the facing posterior), :func:`choose_goal`,
  :func:`predict` (what each candidate move leads to), :func:`look_values`
  (what its looks are worth), :func:`goal_cost` (how far it leaves the goal),
  then the best candidate.
* With walls (``num_walls > 0`` and a map observation, :mod:`reload.policies._walls`):
  :func:`plan_order_paths` orders the targets by shortest-path lengths around
  the walls (a visibility graph) instead of straight lines; :func:`predict`
  moves each candidate as the core does (clamped at the world's edge, pushed out
  of walls) and drops the looks a wall blocks; :func:`goal_cost` prices a goal
  that a wall hides from a candidate's new pose by the path around the walls,
  the approach table read at the path's length and at the bearing of its first
  waypoint, plus what the turns at the path's corners add. Without walls none
  of this runs, so the planner is unchanged.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.fileio import atomic_write
from reload.policies import _walls
from reload.policies.base import view
from reload.sim import core
from reload.sim.formats import action_format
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


def _motion(params: SimParams) -> tuple[float, float]:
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


# ---------------------------------------------------------- approach table ---
def _r_cell(r):
    """The approach table's distance cell of ``r``: the last grid distance <= r
    (clipped to the grid)."""
    rg = jnp.asarray(R_GRID)
    rc = jnp.clip(r, 0.0, rg[-1])
    return jnp.clip(jnp.searchsorted(rg, rc, side="right") - 1, 0, len(R_GRID) - 2)


def _interp3(table, r, phi, psi_, cell=None):
    """Trilinear interpolation of an approach table at (r, phi, psi) (any
    shape); phi and psi are periodic; beyond the last distance the cost grows
    by one step per drive length (added by the caller)."""
    rg = jnp.asarray(R_GRID)
    rc = jnp.clip(r, 0.0, rg[-1])
    i = _r_cell(r) if cell is None else cell
    fr = (rc - rg[i]) / (rg[i + 1] - rg[i])
    x = (phi + 180.0) / PHI_STEP
    y = (psi_ + 180.0) / PSI_STEP
    j0 = jnp.floor(x).astype(jnp.int32)
    k0 = jnp.floor(y).astype(jnp.int32)
    fj, fk = x - j0, y - k0
    nj, nk = table.shape[1], table.shape[2]
    j0, j1 = jnp.mod(j0, nj), jnp.mod(j0 + 1, nj)
    k0, k1 = jnp.mod(k0, nk), jnp.mod(k0 + 1, nk)

    def at(ii, f):
        a = table[ii, j0, k0] * (1 - fk) + table[ii, j0, k1] * fk
        b = table[ii, j1, k0] * (1 - fk) + table[ii, j1, k1] * fk
        return (a * (1 - fj) + b * fj) * f

    return at(i, 1 - fr) + at(i + 1, fr)


def _dp_actions(params: SimParams) -> tuple[np.ndarray, np.ndarray]:
    lin, ang = _motion(params)
    fmt = action_format(params)
    if fmt.discrete:
        return fmt.moves(params)
    drives = np.array([-0.25, 0.0, 0.125, 0.25, 0.5, 0.75, 1.0], np.float32) * lin
    turns = np.linspace(-ang, ang, 9).astype(np.float32)
    s, t = np.meshgrid(drives, turns, indexing="ij")
    return s.ravel(), t.ravel()


def _np_wrap(deg: np.ndarray) -> np.ndarray:
    return 180.0 - np.mod(180.0 - deg, 360.0)


def _corners(r, phi, psi_, shape):
    """Flat indices (8, ...) and weights (8, ...) of the trilinear interpolation
    of a table of ``shape`` at (r, phi, psi) (NumPy; see :func:`_interp3`)."""
    nr, nj, nk = shape
    rc = np.clip(r, 0.0, R_GRID[-1])
    i = np.clip(np.searchsorted(R_GRID, rc, side="right") - 1, 0, nr - 2)
    fr = (rc - R_GRID[i]) / (R_GRID[i + 1] - R_GRID[i])
    x, y = (phi + 180.0) / PHI_STEP, (psi_ + 180.0) / PSI_STEP
    j0, k0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fj, fk = x - j0, y - k0
    idx, wts = [], []
    for di, wi in ((0, 1 - fr), (1, fr)):
        for dj, wj in ((0, 1 - fj), (1, fj)):
            for dk, wk in ((0, 1 - fk), (1, fk)):
                idx.append(((i + di) * nj + np.mod(j0 + dj, nj)) * nk + np.mod(k0 + dk, nk))
                wts.append(wi * wj * wk)
    return np.stack(idx).astype(np.int32), np.stack(wts).astype(np.float32)


TABLE_VERSION = 1  # bump whenever the value iteration below changes


def _cache_path(params: SimParams, look_weight: float, known_facing: bool) -> Path:
    root = os.environ.get("RELOAD_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "reload")
    key = json.dumps([TABLE_VERSION, params.to_dict(), float(look_weight), bool(known_facing)],
                     sort_keys=True)
    return Path(root) / f"approach-{hashlib.sha256(key.encode()).hexdigest()[:20]}.npy"


# the SimParams fields an approach table depends on (motion, sensing, detector);
# the others (numbers of targets and walls, budget, reward scale, ...) do not
# change it, so they are reset to their defaults before caching
TABLE_FIELDS = ("world_size", "fov", "num_classes", "linear_step", "angular_step",
                "discrete_move", "discrete_turn", "distance_weight", "orientation_weight",
                "distance_falloff", "noise_std", "under_robot_eps", "action", "solid_targets",
                "robot_radius", "target_radius")


def approach_table(params: SimParams, look_weight: float, known_facing: bool = True
                   ) -> np.ndarray:
    """:func:`solve_approach_table`, cached in memory and on disk (under
    ``$RELOAD_CACHE_DIR``, else ``~/.cache/reload``; the file name hashes the
    fields in ``TABLE_FIELDS`` and ``TABLE_VERSION``). A missing, unreadable or
    unwritable cache only means solving again (seconds)."""
    canon = SimParams(**{f: getattr(params, f) for f in TABLE_FIELDS})
    return _approach_table(canon, float(look_weight), bool(known_facing))


@functools.lru_cache(maxsize=16)
def _approach_table(params: SimParams, look_weight: float, known_facing: bool) -> np.ndarray:
    path = _cache_path(params, look_weight, known_facing)
    shape = (len(R_GRID), int(360 / PHI_STEP), int(360 / PSI_STEP))
    try:
        table = np.load(path)
        if table.shape == shape and np.all(np.isfinite(table)):
            return table
    except (OSError, ValueError):
        pass
    print(f"planner: solving an approach table (once per machine, about 10 s; cached in "
          f"{path.parent})", file=sys.stderr, flush=True)
    table = solve_approach_table(params, look_weight, known_facing)
    try:
        atomic_write(path, lambda tmp: np.save(tmp, table), suffix=".npy")
    except OSError:
        pass
    return table


def solve_approach_table(params: SimParams, look_weight: float, known_facing: bool = True
                         ) -> np.ndarray:
    """(Nr, Nphi, Npsi) cost, in steps, of the best way to a first look at a
    target, from the robot at distance r from it, at position angle phi around
    it (0 = straight in front of it) and with the target at bearing psi from the
    robot's heading. A step costs 1; the step that brings the target into view
    ends the approach at a cost of ``look_weight`` times the look's expected
    entropy E[H](d, alpha) (alpha = |phi| then; with ``known_facing=False`` the
    facing is unknown and the look's cost is E[H](d) averaged over alpha, so the
    table does not depend on phi). Value iteration to a fixed
    point over the exact kinematics (without the world's edge or walls); the
    geometry of every transition is computed once, so each sweep is a gather."""
    lin, _ = _motion(params)
    tab = entropy_tables(params)
    phis = np.arange(-180.0, 180.0, PHI_STEP)
    psis = np.arange(-180.0, 180.0, PSI_STEP)
    r, ph, ps = np.meshgrid(R_GRID.astype(np.float64), phis, psis, indexing="ij")
    shape = r.shape
    x, y = r * np.cos(np.deg2rad(ph)), r * np.sin(np.deg2rad(ph))
    h = ph + 180.0 - ps  # heading: the target is at bearing psi
    s, t = _dp_actions(params)
    hr = np.deg2rad(h)[..., None]
    x2 = x[..., None] + s * np.cos(hr)
    y2 = y[..., None] + s * np.sin(hr)
    r2 = np.sqrt(x2**2 + y2**2)
    if params.solid_targets:  # the simulator pushes the robot radially out to contact
        out = np.where(r2 < contact(params), contact(params) / np.maximum(r2, 1e-9), 1.0)
        x2, y2 = x2 * out, y2 * out
        r2 = np.sqrt(x2**2 + y2**2)
    ph2 = np.rad2deg(np.arctan2(y2, x2))
    ps2 = _np_wrap(ph2 + 180.0 - (h[..., None] + t))
    seen = (np.abs(ps2) <= 0.5 * params.fov - FOV_SURE) & (r2 >= params.under_robot_eps)
    with jax.ensure_compile_time_eval():
        r2j = jnp.asarray(r2, jnp.float32)
        h_look = np.asarray(lookup_da(tab.h_da, r2j, jnp.asarray(np.abs(ph2), jnp.float32))
                            if known_facing else lookup_dist(tab.h_dist, r2j))
    fixed = np.where(seen, look_weight * h_look, 1.0 + np.maximum(r2 - R_GRID[-1], 0.0) / lin)
    idx, wts = _corners(r2, ph2, ps2, shape)
    wts = np.where(seen[None], 0.0, wts).astype(np.float32)
    v = (r / lin + look_weight).astype(np.float32).ravel()
    fixed = fixed.astype(np.float32)
    # NumPy sweeps (no jit: this runs once per SimParams, possibly while a
    # policy is being traced, where a jitted loop would be staged instead)
    for _ in range(200):
        q = fixed + np.einsum("c...,c...->...", wts, v[idx])
        nv = q.min(axis=-1).ravel()
        delta = float(np.max(np.abs(nv - v)))
        v = nv
        if delta < 1e-3:
            break
    return v.reshape(shape)


def approach_cost(table, r, phi, psi_, params: SimParams, cell=None):
    """:func:`approach_table` interpolated at any (r, phi, psi) (``cell``: the
    distance cells of ``r``, if already found, :func:`_r_cell`)."""
    lin, _ = _motion(params)
    return (_interp3(jnp.asarray(table), r, phi, psi_, cell)
            + jnp.maximum(r - R_GRID[-1], 0.0) / lin)


# ------------------------------------------------------------ visiting order ---
def _search_orders(legs, n, todo, budget, h_visit, params: SimParams, first=None):
    """The order search :func:`plan_order` and :func:`plan_order_paths` share;
    they differ only in how long a leg takes. ``legs`` holds three functions
    over a per-order travel state (batched over the P orders searched):
    ``start(p)`` the state at the robot; ``arrive(st, k, t)`` the arrival step
    at target ``k`` (P,) when leaving at step ``t``, and what ``advance`` needs;
    ``advance(st, k, act, aux)`` the state after visiting ``k`` where ``act``;
    ``to_all(st)`` (P, T) the steps to every target (only past 7 slots, to
    complete each prefix greedily)."""
    tab = entropy_tables(params)
    perms = jnp.asarray(tab.perms)  # (P, L), L = T when exact
    p = perms.shape[0]
    st = legs.start(p)
    t = jnp.zeros((p,))
    val = jnp.zeros((p,))
    arrive = jnp.full((p, n), jnp.inf)
    order = jnp.zeros((p, n), jnp.int32)
    used = jnp.zeros((p, n), bool)
    first_k = jnp.full((p,), -1, jnp.int32)
    gain = 1.0 - h_visit
    rows = jnp.arange(p)
    for i in range(n):
        if i < perms.shape[1]:
            k = perms[:, i]
        else:  # greedy completion: the unused slot reached soonest, todo ones first
            score = jnp.where(used, jnp.inf, jnp.where(todo[None, :], legs.to_all(st), 1e30))
            k = jnp.argmin(score, axis=1).astype(jnp.int32)
        act = todo[k] & ~used[rows, k]
        t_new, aux = legs.arrive(st, k, t)
        val = val + jnp.where(act, jnp.maximum(budget - t_new, 0.0) * gain, 0.0)
        arrive = arrive.at[:, i].set(jnp.where(act, t_new, jnp.inf))
        order = order.at[:, i].set(k)
        used = used.at[rows, k].set(True)
        first_k = jnp.where((first_k < 0) & act, k, first_k)
        t = jnp.where(act, t_new + 1.0, t)
        st = legs.advance(st, k, act, aux)
    if first is not None:
        val = val + jnp.where((first >= 0) & (first_k == first), 1e6, 0.0)
    best = jnp.argmax(val)
    arr = jnp.full((n,), jnp.inf).at[order[best]].set(arrive[best])
    reach = todo & (arr < budget)
    rate = jnp.sum(jnp.where(reach, gain, 0.0))
    return first_k[best], jnp.where(todo, arr, jnp.inf), rate


class _Legs(NamedTuple):
    start: Callable
    arrive: Callable
    advance: Callable
    to_all: Callable


def plan_order(dx, dy, todo, budget, h_visit, params: SimParams, first=None):
    """Best visiting order of the targets in ``todo``: an exact search over all
    permutations up to 7 target slots; beyond, every ordered prefix of
    :func:`permutations`, each completed greedily (next, the target reached
    soonest). Value of an order: sum over its targets of
    ``max(R - t_k, 0) * (1 - h_visit)``, t_k its arrival step (one step per
    drive length, plus turning beyond the first step's turn, plus one step per
    visit). Returns (first target or -1, arrival steps (T,), value lost per
    step of delay: the sum of 1 - h_visit over the targets reached in time)."""
    lin, ang = _motion(params)

    def steps(vx, vy, hx, hy):
        dist = jnp.sqrt(vx**2 + vy**2)
        ux, uy = vx / jnp.maximum(dist, 1e-6), vy / jnp.maximum(dist, 1e-6)
        turn_deg = jnp.rad2deg(jnp.arccos(jnp.clip(ux * hx + uy * hy, -1.0, 1.0)))
        legs = 1.0 + jnp.maximum(dist - lin, 0.0) / lin + jnp.maximum(turn_deg - ang, 0.0) / ang
        return legs, ux, uy

    def start(p):  # position and current travel direction (body frame)
        return jnp.zeros((p,)), jnp.zeros((p,)), jnp.zeros((p,)), jnp.ones((p,))

    def arrive(st, k, t):
        px, py, hx, hy = st
        legs, ux, uy = steps(dx[k] - px, dy[k] - py, hx, hy)
        return t + legs, (ux, uy)

    def advance(st, k, act, aux):
        px, py, hx, hy = st
        ux, uy = aux
        return (jnp.where(act, dx[k], px), jnp.where(act, dy[k], py),
                jnp.where(act, ux, hx), jnp.where(act, uy, hy))

    def to_all(st):
        px, py, hx, hy = st
        return steps(dx[None, :] - px[:, None], dy[None, :] - py[:, None],
                     hx[:, None], hy[:, None])[0]

    return _search_orders(_Legs(start, arrive, advance, to_all), dx.shape[0], todo, budget,
                          h_visit, params, first)


def plan_order_paths(length, dist, todo, budget, h_visit, params: SimParams, first=None):
    """:func:`plan_order` with walls: the same search and value of an order, but
    each leg is the shortest path around the walls, ``length`` (T,) from the
    robot and ``dist`` (the visibility graph's node distances, targets first)
    between targets, one step per drive length plus one per visit (no turning
    term: a path's corners are where it turns). A target with no path is never
    reached in time. Same returns as :func:`plan_order`."""
    lin, _ = _motion(params)
    nt = length.shape[0]
    dtt = dist[:nt, :nt]

    def start(p):  # the last target visited, -1 = the robot
        return jnp.full((p,), -1, jnp.int32)

    def arrive(prev, k, t):
        leg = jnp.where(prev < 0, length[k], dtt[jnp.maximum(prev, 0), k])
        return t + 1.0 + jnp.maximum(leg - lin, 0.0) / lin, None

    def advance(prev, k, act, _):
        return jnp.where(act, k, prev)

    def to_all(prev):
        leg = jnp.where(prev[:, None] < 0, length[None, :], dtt[jnp.maximum(prev, 0)])
        return 1.0 + jnp.maximum(leg - lin, 0.0) / lin

    return _search_orders(_Legs(start, arrive, advance, to_all), nt, todo, budget, h_visit,
                          params, first)


# ---------------------------------------------------------------- memory ---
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


# ------------------------------------------------------------------ goal ---
class Goal(NamedTuple):
    index: jax.Array  # () int32 slot of the goal, valid when ``has``
    has: jax.Array  # () bool
    explore: jax.Array  # () bool: a first close look is still to be had somewhere
    rate: jax.Array  # () value lost per step of delay in reaching the goal
    arrive: jax.Array  # (T,) planned arrival steps of the targets still to visit


def expected_look_entropy(tab: Tables, d, from_t, w):
    """E[H] of a look at distance ``d`` from direction ``from_t`` (target -> robot,
    planner's frame), averaged over the facing posterior ``w`` (..., K)."""
    a = jnp.abs(wrap(from_t[..., None] - hypotheses()))
    h = lookup_da(tab.h_da, jnp.broadcast_to(d[..., None], a.shape), a)
    return jnp.sum(h * w, axis=-1)


def _fma32(a, b, c):
    """fl32(a * b + c) rounded once, as a fused multiply-add (which JAX does not
    expose): the product of two float32 is exact in float64, the float64 sum is
    made round-to-odd (its exact error by TwoSum decides the last bit), and
    rounding that to float32 is then the correctly rounded result (Boldo and
    Melquiond, "Emulation of FMA and correctly rounded sums: proved algorithms
    using rounding to odd", 2008)."""
    with jax.enable_x64(True):
        x = a.astype(jnp.float64) * b.astype(jnp.float64)
        y = c.astype(jnp.float64)
        s = x + y
        bb = s - x
        err = (x - (s - bb)) + (y - bb)
        bits = jax.lax.bitcast_convert_type(s, jnp.uint64)
        fix = (err != 0) & ((bits & 1) == 0)
        bits = jnp.where(fix, jnp.where((err > 0) == (s > 0), bits + 1, bits - 1), bits)
        return jax.lax.bitcast_convert_type(bits, jnp.float64).astype(jnp.float32)


def _lookup_da_unfused(table: np.ndarray, d: jax.Array, alpha: jax.Array,
                       zero: jax.Array) -> jax.Array:
    """:func:`lookup_da` with every product rounded before it is added, as the
    dense call's fused reduction computes it; XLA's own loop fusions would
    contract ``a * b + c * d`` into a fused multiply-add (rounded once). Each
    product passes through its bits or'ed with ``zero`` (an int32 0 that the
    compiler cannot see is 0), so no add can be fused with it."""
    def rounded(p):
        bits = jax.lax.bitcast_convert_type(p, jnp.int32) | zero
        return jax.lax.bitcast_convert_type(bits, jnp.float32)

    x = jnp.clip(d / D_STEP, 0.0, table.shape[0] - 1.001)
    y = jnp.clip(alpha / A_STEP, 0.0, table.shape[1] - 1.001)
    i, j = jnp.floor(x).astype(jnp.int32), jnp.floor(y).astype(jnp.int32)
    fx, fy = x - i, y - j
    t = jnp.asarray(table)
    a = rounded(t[i, j] * (1 - fy)) + rounded(t[i, j + 1] * fy)
    b = rounded(t[i + 1, j] * (1 - fy)) + rounded(t[i + 1, j + 1] * fy)
    return rounded(a * (1 - fx)) + rounded(b * fx)


def _dense_order_mean(tab: Tables, d, from_t, w, zero):
    """:func:`expected_look_entropy` of looks (N,) under posteriors ``w`` (N, K),
    summed over the hypotheses in the order the dense call's fused reduction
    (XLA CPU's YNN fusion of the vmapped (B, C, T, K) sum) uses: two running
    sums, of the even and of the odd hypotheses, each a chain of fused
    multiply-adds, then added, each product of the interpolation rounded
    (:func:`_lookup_da_unfused`). Found by reading the compiled HLO and matching
    emulations against it (jaxlib 0.10.2, x86 CPU); the values are the dense
    call's to the bit on the harness's episodes (tests/test_planner.py), and a
    compiler that sums otherwise fails that test."""
    a = jnp.abs(wrap(from_t[..., None] - hypotheses()))
    h = _lookup_da_unfused(tab.h_da, jnp.broadcast_to(d[..., None], a.shape), a, zero)
    acc = [jnp.zeros(d.shape, jnp.float32), jnp.zeros(d.shape, jnp.float32)]
    for k in range(h.shape[-1]):
        acc[k % 2] = _fma32(h[..., k], w[..., k], acc[k % 2])
    return acc[0] + acc[1]


# a batch of decisions (the harness's vmap) evaluates only the looks that count:
# on the harness's episodes about 5% of the (candidate, target) pairs bring their
# target into view, and the others' look values are discarded, so computing the
# expected entropy of every pair under each of the FACING_BINS hypotheses was
# most of a decision's time. A batch evaluates its counted pairs in the smallest
# of these capacities (pairs // share) that holds them, or, with more, densely.
SPARSE_SHARES = (32, 16, 8)


@functools.lru_cache(maxsize=16)
def _look_entropy_fn(params: SimParams) -> Callable:
    """``f(d, from_t, w, active) -> (C, T)``: :func:`expected_look_entropy` of the
    looks from distances ``d`` and directions ``from_t`` (C, T) under the facing
    posteriors ``w`` (T, K), exact where ``active`` and unspecified (finite)
    elsewhere. One call computes every pair; under ``vmap`` (a batch of decisions)
    only the active pairs of the whole batch are, by :func:`_dense_order_mean`,
    which rounds and sums as XLA's compilation of the dense batch does, so the
    active values are the dense ones to the bit (tests/test_planner.py). A batch
    with more active pairs than the largest capacity runs the dense computation."""
    tab = entropy_tables(params)

    def dense(d, from_t, w):
        return expected_look_entropy(tab, d, from_t, w[None])

    @jax.custom_batching.custom_vmap
    def f(d, from_t, w, active):
        return dense(d, from_t, w)

    @f.def_vmap
    def _batched(axis_size, in_batched, d, from_t, w, active):
        d, from_t, w, active = (x if b else jnp.broadcast_to(x, (axis_size,) + x.shape)
                                for x, b in zip((d, from_t, w, active), in_batched, strict=True))
        shape = d.shape  # (B, C, T)
        n = math.prod(shape)
        caps = sorted({max(n // share, 1) for share in SPARSE_SHARES})

        def sparse(cap):
            flat = active.reshape(-1)
            (idx,) = jnp.nonzero(flat, size=cap, fill_value=n)
            ok = idx < n
            i = jnp.where(ok, idx, 0)
            lane, t = i // (shape[1] * shape[2]), i % shape[2]
            h = _dense_order_mean(tab, d.reshape(-1)[i], from_t.reshape(-1)[i], w[lane, t],
                                  zero)
            return jnp.zeros((n,), h.dtype).at[idx].set(h, mode="drop").reshape(shape)

        def full():
            return jax.vmap(dense)(d, from_t, w)

        count = jnp.sum(active.astype(jnp.int32))
        zero = (count < 0).astype(jnp.int32)  # 0, but not a constant
        tier = sum((count > cap).astype(jnp.int32) for cap in caps)
        branches = [functools.partial(sparse, cap) for cap in caps] + [full]
        return jax.lax.switch(tier, branches), True

    return f


def best_look_entropy(tab: Tables, w, d0: float = 2.0):
    """(T,) the lowest expected entropy of a look from distance ``d0`` over the
    viewing directions, under each target's facing posterior ``w`` (T, K)."""
    dirs = hypotheses()  # candidate viewing directions = the hypotheses
    a = jnp.abs(wrap(dirs[:, None] - dirs[None, :]))  # (dir, K)
    h = lookup_da(tab.h_da, jnp.full(a.shape, d0), a)  # (dir, K)
    return jnp.min(w @ h.T, axis=-1)


def choose_goal(o, carry: PlanCarry, mem: Memory, params: SimParams, cfg: PlanConfig,
                paths: _walls.Paths | None = None, gr: _walls.Graph | None = None) -> Goal:
    """The next target of the best visiting order among those not yet visited;
    when every target is visited (or none can be reached), the visited target
    whose mean entropy the best reachable look would lower most,
    (Hbar - E[H]_best) * R / (n + 1 + dwell), or none if no look pays. With
    walls (``paths``, ``gr`` of :func:`reload.policies._walls.plan`), travel is
    measured along the shortest paths around them."""
    tab = entropy_tables(params)
    budget = o.budget.astype(jnp.float32)
    hbar = jnp.where(o.mask, o.entropy, 1.0)
    todo = o.mask & ~mem.visited
    keep = (carry.goal >= 0) & todo[jnp.maximum(carry.goal, 0)]
    h_visit = float(tab.h_dist[near_index(params)])
    if paths is None:
        first, arrive, rate = plan_order(o.dx, o.dy, todo, budget, h_visit, params,
                                         first=jnp.where(keep, carry.goal, -1))
    else:
        first, arrive, rate = plan_order_paths(paths.length, gr.dist, todo, budget, h_visit,
                                               params, first=jnp.where(keep, carry.goal, -1))
    explore = (first >= 0) & jnp.any(todo & (arrive < budget))
    n = mem.count.astype(jnp.float32)
    h_best = best_look_entropy(tab, mem.facing_w, 2.0 + contact(params))
    travel = o.distance if paths is None else jnp.where(
        jnp.isfinite(paths.length), paths.length, o.distance)
    steps = travel / _motion(params)[0]
    gain = (hbar - h_best) * jnp.maximum(budget - steps, 0.0) / (n + 1.0 + cfg.dwell_guess)
    gain = jnp.where(o.mask & mem.visited, gain, -jnp.inf)
    rev = jnp.argmax(gain).astype(jnp.int32)
    rev_ok = gain[rev] > 0
    index = jnp.where(explore, first, rev).astype(jnp.int32)
    rate = jnp.where(explore, rate,
                     cfg.endgame_weight * jnp.maximum(gain[rev], 0.0) / jnp.maximum(budget, 1.0))
    return Goal(index, explore | rev_ok, explore, rate, arrive)


# ------------------------------------------------------------- candidates ---
def candidates(params: SimParams, cfg: PlanConfig) -> tuple[jax.Array, jax.Array]:
    """(drive units, turn degrees) of every candidate move."""
    lin, ang = _motion(params)
    fmt = action_format(params)
    if fmt.discrete:
        return tuple(jnp.asarray(x) for x in fmt.moves(params))
    drives = jnp.linspace(0.0, lin, cfg.drive_grid)
    if cfg.back_drive:
        drives = jnp.concatenate([jnp.array([-0.25 * lin]), drives])
    turns = jnp.linspace(-ang, ang, cfg.turn_grid)
    s, t = jnp.meshgrid(drives, turns, indexing="ij")
    return s.ravel(), t.ravel()


class Prediction(NamedTuple):
    dist: jax.Array  # (C, T) distance to each target after the move
    bearing: jax.Array  # (C, T) its bearing from the new heading
    from_t: jax.Array  # (C, T) direction target -> robot, planner's heading frame
    in_view: jax.Array  # (C, T) bool, may be in view (within FOV_MARGIN of the edge)
    sure: jax.Array  # (C, T) bool, certainly in view
    pos: jax.Array | None = None  # (C, 2) with walls: new position, robot-centred world frame
    heading_w: jax.Array | None = None  # (C,) with walls: new heading, world degrees


def predict(o, s, tau, heading, params: SimParams, pose=None,
            gr: _walls.Graph | None = None) -> Prediction:
    """Where every target would be after each candidate move (drive, then turn).
    ``pose`` (oracle only: world position and heading) clamps the drive at the
    world's edge as the simulator does. With walls (``gr``, from a map
    observation) the drive is clamped at the world's edge and pushed out of the
    walls as the core does, and a look that a wall blocks is not made."""
    new_pos = heading_w = None
    if gr is not None:
        c, sn = o.frame[0], o.frame[1]
        r = params.robot_radius
        lo, hi = o.world[0:2] + r, o.world[2:4] - r
        q = jnp.clip(jnp.stack([s * c, s * sn], axis=-1), lo, hi)
        q = jax.vmap(lambda x: core.push_out_of_walls(x, o.walls, r))(q)
        new_pos = jnp.clip(q, lo, hi)
        px, py = _walls.world_to_body(new_pos[:, 0], new_pos[:, 1], o.frame)
        heading_w = jnp.rad2deg(core.arctan2(sn, c)) + tau
    elif pose is not None:
        pos, head = pose
        hr = jnp.deg2rad(head)
        wx = jnp.clip(pos[0] + s * jnp.cos(hr), params.lo, params.hi) - pos[0]
        wy = jnp.clip(pos[1] + s * jnp.sin(hr), params.lo, params.hi) - pos[1]
        # the drive as a (right, forward) displacement in the body frame
        px, py = wx * jnp.sin(hr) - wy * jnp.cos(hr), wx * jnp.cos(hr) + wy * jnp.sin(hr)
    else:
        px, py = jnp.zeros_like(s), s
    if params.solid_targets:
        qx, qy = push_out(o.dx[None, :] - px[:, None], o.dy[None, :] - py[:, None],
                          o.mask[None, :], params)
        ndx, ndy = drive_then_turn(qx, qy, 0.0, tau[:, None])
    else:
        ndx, ndy = drive_then_turn(o.dx[None, :] - px[:, None], o.dy[None, :], py[:, None],
                                   tau[:, None])
    nd = jnp.sqrt(ndx**2 + ndy**2)
    nb = psi(ndx, ndy)
    from_t = heading + tau[:, None] + psi(-ndx, -ndy)
    # a look is certain only well inside the FOV; one near its edge may happen
    # (rounding): the looks a move may make by accident count with the margin
    ok = (nd >= params.under_robot_eps) & o.mask[None, :]
    if gr is not None:
        tx, ty = _walls.body_to_world(o.dx, o.dy, o.frame)
        tw = jnp.stack([tx, ty], axis=-1)
        blocked = jax.vmap(lambda x: core.sight_blocked(x, tw, o.walls))(new_pos)
        ok = ok & ~blocked
    in_view = (jnp.abs(nb) <= 0.5 * params.fov + FOV_MARGIN) & ok
    sure = (jnp.abs(nb) <= 0.5 * params.fov - FOV_SURE) & ok
    return Prediction(nd, nb, from_t, in_view, sure, new_pos, heading_w)


def look_values(o, mem: Memory, goal: Goal, pred: Prediction, params: SimParams,
                cfg: PlanConfig, stalled=False) -> jax.Array:
    """(C,) what each candidate's looks are worth, in entropy-steps, for every
    target but the goal (whose looks :func:`goal_cost` prices).

    A visited target: R * (Hbar - Hbar'), the exact expected change of its mean
    over the rest of the episode. A target still to be visited (planned arrival
    t_k): the gain until its visit minus the loss after it, since a look now
    dilutes the close looks to come (``dwell_guess`` of them). While
    ``stalled``, looks stop counting against a move (only gains count)."""
    tab = entropy_tables(params)
    budget = o.budget.astype(jnp.float32)
    hbar = jnp.where(o.mask, o.entropy, 1.0)[None, :]
    n = mem.count.astype(jnp.float32)[None, :]
    is_goal = (jnp.arange(params.max_targets) == goal.index)[None, :] & goal.has
    counted = pred.in_view & ~is_goal
    # only the counted pairs' values are used below (the rest are masked out)
    h_new = _look_entropy_fn(params)(pred.dist, pred.from_t, mem.facing_w, counted)
    h_close = float(tab.h_dist[near_index(params)])
    new_mean = (n * hbar + h_new) / (n + 1.0)
    v_known = budget * (hbar - new_mean)
    d = cfg.dwell_guess
    tk = jnp.where(jnp.isfinite(goal.arrive), jnp.minimum(goal.arrive, budget), budget)[None, :]
    without = (n * hbar + d * h_close) / (n + d)
    with_ = (n * hbar + h_new + d * h_close) / (n + 1.0 + d)
    v_future = tk * (hbar - new_mean) - (budget - tk) * (with_ - without)
    v = jnp.where(mem.visited[None, :], v_known, v_future)
    v = jnp.where(stalled, jnp.maximum(v, 0.0), v)
    return jnp.sum(jnp.where(counted, v, 0.0), axis=1)


def goal_cost(goal: Goal, mem: Memory, pred: Prediction, params: SimParams,
              cfg: PlanConfig, gr: _walls.Graph | None = None) -> jax.Array:
    """(C,) the approach cost of the goal after each candidate, in steps: the
    first look's ``look_weight * E[H]`` if the move brings it into view, else
    the approach table's cost from the new pose.

    With the facing known (a one-hot posterior) that is the table of the true
    facing. With a spread posterior, averaging the per-facing costs would
    assume that the facing becomes known before the look (and so would always
    put the look off); instead the cost blends the posterior average with the
    unknown-facing table, by how concentrated the posterior is (1 minus its
    normalised entropy).

    With walls (``gr``): from a new pose where the straight line to the goal
    crosses a grown wall, the cost is the unknown-facing table read at the
    length of the shortest path around the walls and at the bearing of its first
    waypoint (as if the goal lay that far down the path), plus, for each corner
    of the path, what a turn by its angle adds to a long approach in the same
    table, plus ``later_margin``. (Without the corners' turns, passing a corner
    would look like a loss to the one-step look-ahead.)"""
    k = cfg.look_weight
    tab = entropy_tables(params)
    g = goal.index
    d, b, ft = pred.dist[:, g], pred.bearing[:, g], pred.from_t[:, g]
    seen = pred.sure[:, g]
    w = mem.facing_w[g]  # (K,)
    phi = wrap(ft[:, None] - hypotheses()[None, :])  # (C, K) position angle off each facing
    d_k = jnp.broadcast_to(d[:, None], phi.shape)
    # the table's distance cell is per candidate: found once, then broadcast
    # over the facings (the same cells as searching for every (candidate, facing))
    cell = jnp.broadcast_to(_r_cell(d)[:, None], phi.shape)
    later = approach_cost(approach_table(params, k), d_k, phi,
                          jnp.broadcast_to(b[:, None], phi.shape), params, cell)
    now = k * lookup_da(tab.h_da, d_k, jnp.abs(phi))
    # the table interpolates between cells, which near the target makes it a
    # little optimistic about getting closer first: putting a look off costs
    # ``later_margin`` steps more than the table says
    known = jnp.where(seen[:, None], now, later + cfg.later_margin) @ w
    unknown = jnp.where(seen, k * lookup_dist(tab.h_dist, d),
                        approach_cost(approach_table(params, k, False), d, jnp.zeros_like(d), b,
                                      params) + cfg.later_margin)
    conc = 1.0 + jnp.sum(jax.scipy.special.xlogy(w, w)) / math.log(FACING_BINS)
    cost = conc * known + (1.0 - conc) * unknown
    if gr is None:
        return cost
    table = approach_table(params, k, False)
    far = float(R_GRID[-1])

    def turn_cost(deg):  # what a turn of ``deg`` adds to a long approach, in steps
        return (approach_cost(table, jnp.full_like(deg, far), jnp.zeros_like(deg), deg, params)
                - approach_cost(table, jnp.full_like(deg, far), jnp.zeros_like(deg),
                                jnp.zeros_like(deg), params))

    length, hop, direct, j = _walls.path_length_from(gr, pred.pos, g)
    nxt, later_turns = _walls.corner_costs(gr, g, turn_cost)
    rel = hop - pred.pos
    hop_b = wrap(jnp.rad2deg(core.arctan2(rel[:, 1], rel[:, 0])) - pred.heading_w)
    at_hop = jnp.where(nxt[j] == j, 0.0,
                       turn_cost(_walls.turn_angle(pred.pos, hop, gr.nodes[nxt[j]])))
    around = (approach_cost(table, length, jnp.zeros_like(length), hop_b, params)
              + at_hop + later_turns[j] + cfg.later_margin)
    return jnp.where(direct | seen | ~jnp.isfinite(length), cost, around)


# ---------------------------------------------------------------- decide ---
def decide(obs, carry: PlanCarry, params: SimParams, cfg: PlanConfig = PlanConfig(),
           facing=None, pose=None):
    """One decision. Returns ``(turn_deg, drive_units, discrete_index, new_carry)``.

    ``facing`` (T,) is each target's facing direction relative to the robot's
    heading (degrees, counter-clockwise), known only to the oracle; ``pose`` (the
    robot's world position and heading), also the oracle's only, lets the
    prediction clamp moves at the world's edge as the simulator does.
    """
    o = view(obs, params)
    learn = facing is None and cfg.learn_facing
    mem = update_memory(o, carry, params, cfg, learn, facing)
    gr = paths = None
    if params.num_walls and _walls.has_map(o):  # plan around the walls
        gr, paths = _walls.plan(o, params)
    goal = choose_goal(o, carry, mem, params, cfg, paths, gr)
    s, tau = candidates(params, cfg)
    pred = predict(o, s, tau, carry.heading, params, pose, gr)
    cost = goal_cost(goal, mem, pred, params, cfg, gr)
    # stall guard: the one-step look-ahead can hold still where every way on
    # shows some other target from afar (the approach table knows only the
    # goal); after ``stall_steps`` without lowering the goal's cost such looks
    # stop counting against a move
    stalled = (carry.stall >= cfg.stall_steps) & (goal.index == carry.goal)
    looks = look_values(o, mem, goal, pred, params, cfg, stalled)
    score = looks - jnp.where(goal.has, goal.rate, 0.0) * cost
    # a tie-break towards small moves (no goal: stay)
    lin, ang = _motion(params)
    score = score - 1e-4 * (jnp.abs(s) / max(lin, 1e-6) + jnp.abs(tau) / max(ang, 1e-6))
    best = jnp.argmax(score)

    # the planner cannot see the world's edge, so a goal whose approach runs
    # beyond it could hold the robot pushing against it; after
    # ``give_up_steps`` without lowering the goal's cost it is given up
    same = goal.index == carry.goal
    now_cost = cost[best]
    progress = now_cost < carry.best_cost - 0.25
    best_cost = jnp.where(same & ~progress, carry.best_cost, now_cost)
    stall = jnp.where(same & ~progress & goal.has, carry.stall + 1, 0)
    give_up = (stall >= cfg.give_up_steps) & goal.explore
    visited = mem.visited | (give_up & (jnp.arange(params.max_targets) == goal.index))
    stall = jnp.where(give_up, 0, stall)

    heading = core.mod360(carry.heading + tau[best])
    new = PlanCarry(jnp.array(True), jnp.where(goal.has, goal.index, -1).astype(jnp.int32),
                    visited, mem.count, jnp.where(o.mask, o.entropy, 1.0), heading,
                    mem.facing_ll, best_cost, stall.astype(jnp.int32))
    return tau[best], s[best], best.astype(jnp.int32), new


def act(obs, carry: PlanCarry, params: SimParams, cfg: PlanConfig, facing=None, pose=None):
    """:func:`decide`, then the action in the env's format (always in range)."""
    tau, s, idx, new = decide(obs, carry, params, cfg, facing, pose)
    if action_format(params).discrete:
        return idx, new
    lin, ang = _motion(params)
    v = jnp.clip(s / lin, -1.0, 1.0) if lin > 0 else jnp.zeros(())
    w = jnp.clip(tau / ang, -1.0, 1.0) if ang > 0 else jnp.zeros(())
    return jnp.stack([v, w]).astype(jnp.float32), new
