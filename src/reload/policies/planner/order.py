"""The visiting order of the targets not yet looked at from close range: exact
search over all permutations up to 7 targets; beyond, over order prefixes
completed greedily; in straight lines or along paths around the walls.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from reload.policies.planner.tables import entropy_tables, motion
from reload.sim.params import SimParams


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
    lin, ang = motion(params)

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
    lin, _ = motion(params)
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
