"""The planner's goal: the next target of the best visiting order, or the visited
target a better look would improve most, and the cost of reaching it from each
candidate's new pose.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.policies import wall_paths
from reload.policies.planner.approach import approach_cost, approach_table, r_cell
from reload.policies.planner.belief import Memory, PlanCarry, hypotheses
from reload.policies.planner.moves import Prediction
from reload.policies.planner.order import plan_order, plan_order_paths
from reload.policies.planner.tables import (
    FACING_BINS,
    R_GRID,
    PlanConfig,
    Tables,
    contact,
    entropy_tables,
    lookup_da,
    lookup_dist,
    motion,
    near_index,
    wrap,
)
from reload.sim import core
from reload.sim.params import SimParams


class Goal(NamedTuple):
    index: jax.Array  # () int32 slot of the goal, valid when ``has``
    has: jax.Array  # () bool
    explore: jax.Array  # () bool: a first close look is still to be had somewhere
    rate: jax.Array  # () value lost per step of delay in reaching the goal
    arrive: jax.Array  # (T,) planned arrival steps of the targets still to visit


def best_look_entropy(tab: Tables, w, d0: float = 2.0):
    """(T,) the lowest expected entropy of a look from distance ``d0`` over the
    viewing directions, under each target's facing posterior ``w`` (T, K)."""
    dirs = hypotheses()  # candidate viewing directions = the hypotheses
    a = jnp.abs(wrap(dirs[:, None] - dirs[None, :]))  # (dir, K)
    h = lookup_da(tab.h_da, jnp.full(a.shape, d0), a)  # (dir, K)
    return jnp.min(w @ h.T, axis=-1)


def choose_goal(o, carry: PlanCarry, mem: Memory, params: SimParams, cfg: PlanConfig,
                paths: wall_paths.Paths | None = None, gr: wall_paths.Graph | None = None) -> Goal:
    """The next target of the best visiting order among those not yet visited;
    when every target is visited (or none can be reached), the visited target
    whose mean entropy the best reachable look would lower most,
    (Hbar - E[H]_best) * R / (n + 1 + dwell), or none if no look pays. With
    walls (``paths``, ``gr`` of :func:`reload.policies.wall_paths.plan`), travel is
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
    steps = travel / motion(params)[0]
    gain = (hbar - h_best) * jnp.maximum(budget - steps, 0.0) / (n + 1.0 + cfg.dwell_guess)
    gain = jnp.where(o.mask & mem.visited, gain, -jnp.inf)
    rev = jnp.argmax(gain).astype(jnp.int32)
    rev_ok = gain[rev] > 0
    index = jnp.where(explore, first, rev).astype(jnp.int32)
    rate = jnp.where(explore, rate,
                     cfg.endgame_weight * jnp.maximum(gain[rev], 0.0) / jnp.maximum(budget, 1.0))
    return Goal(index, explore | rev_ok, explore, rate, arrive)


def goal_cost(goal: Goal, mem: Memory, pred: Prediction, params: SimParams,
              cfg: PlanConfig, gr: wall_paths.Graph | None = None) -> jax.Array:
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
    cell = jnp.broadcast_to(r_cell(d)[:, None], phi.shape)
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

    length, hop, direct, j = wall_paths.path_length_from(gr, pred.pos, g)
    nxt, later_turns = wall_paths.corner_costs(gr, g, turn_cost)
    rel = hop - pred.pos
    hop_b = wrap(jnp.rad2deg(core.arctan2(rel[:, 1], rel[:, 0])) - pred.heading_w)
    at_hop = jnp.where(nxt[j] == j, 0.0,
                       turn_cost(wall_paths.turn_angle(pred.pos, hop, gr.nodes[nxt[j]])))
    around = (approach_cost(table, length, jnp.zeros_like(length), hop_b, params)
              + at_hop + later_turns[j] + cfg.later_margin)
    return jnp.where(direct | seen | ~jnp.isfinite(length), cost, around)
