"""The thesis's hand-crafted policy (docs/semantics.md section 6), exactly.

At the episode's first step it sets ``time_per_target = floor(B / M)``. It keeps
a current target and counts the steps spent on it, travel included. When it has
no current target, or the count exceeds ``time_per_target``, it removes the
current target from the unvisited list, picks the nearest unvisited one
(Euclidean distance) and restarts the count at 1; otherwise the count grows by
one. Each step: heading error ``e`` = bearing to the current target minus the
heading, wrapped to (-180, 180]; if ``|e| > HEADING_TOLERANCE`` it turns in
place, ``w = clip(e / 20, -1, 1)``, ``v = 0``; else, if the distance is over 20,
it drives, ``v = min(1, distance / 20)``, ``w = 0``; else it stays. With no
unvisited target left it stays.

The original compares ``e`` with 0 exactly (in float64); in float32 a turn by
``e`` leaves an error of a few ulp, so we treat ``|e| <= 1e-3`` degrees as 0.
It reads only the observation (relative or absolute format, see
:func:`reload.policies.base.view`).

**Walls** (beyond the thesis; only when ``num_walls > 0``, so without walls the
policy is the thesis's, bit for bit). The policy then runs in the map
observation (``relative+counts+map``, :meth:`HandcraftedPolicy.params_override`
switches to it), which holds the walls, and goes *around* them rather than into
them: distances become shortest-path lengths around the walls grown by the
robot's radius (a visibility graph, :mod:`reload.policies.wall_paths`), so "nearest
unvisited" is nearest by path, and it steers not at the current target but at
the first waypoint of the path to it, a corner just outside a grown wall. While
the straight line to the target is clear, the waypoint is the target and the
rule above is unchanged; towards a corner it turns in place as above, then
drives the full distance to it (``v = min(1, d / 20)``, no 20-unit stop). A
target with no path (the robot or the target boxed in by walls and the world's
edge) ranks after every reachable one; when it is the current target the robot
turns to face it and stays, looking if no wall blocks the view, rather than
push against a wall. Because every leg of the path stays clear of the grown
walls, the robot is never pushed back by a wall and never stalls against one.

Beyond the thesis (docs/scenarios.md), two options change it, and only them:

* ``solid_targets``: the robot cannot come closer than ``robot_radius +
  target_radius`` (50) to a target's centre, so it drives while the gap
  ``d - 50`` exceeds ``SOLID_GAP`` = 1 unit, ``v = min(1, gap / 20)``, and stops at
  contact, facing the target (the thesis's rule would push against it).
* ``known_targets=False``: a slot stays empty until its target has been in view.
  The policy **explores** (:mod:`reload.policies.explore`: spin in place 1 1/4
  turns, then an expanding square spiral with a spin at each corner) first for one
  spin, whatever it knows, and later whenever it has no known target left to visit;
  it stops exploring once all M targets are known or after 50% of the budget B in
  exploration steps. Otherwise it acts as the thesis's rule on the targets it knows
  (time_per_target is still floor(B / M)); a target found later joins the
  unvisited list.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.policies import explore as _explore
from reload.policies import wall_paths
from reload.policies.base import Policy, twist_or_discrete, view
from reload.sim.params import SimParams

HEADING_TOLERANCE = 1e-3  # degrees
#: the observation the policy switches to when the world has walls
MAP_OBSERVATION = "relative+counts+map"
SOLID_GAP = 1.0  # units: with solid targets, drive while the gap to contact exceeds this


class HandcraftedCarry(NamedTuple):
    started: jax.Array  # () bool
    time_per_target: jax.Array  # () int32
    current: jax.Array  # () int32, -1 = none
    count: jax.Array  # () int32
    visited: jax.Array  # (T,) bool: removed from the unvisited list
    explore: jax.Array  # () int32 exploration steps taken (known_targets=False)
    initial_budget: jax.Array  # () int32 B, the budget at the first step


def handcrafted_decide(obs, carry: HandcraftedCarry, params: SimParams):
    """One decision: ``(v, w, new_carry)`` in twist units (before format)."""
    o = view(obs, params)
    m = o.num_targets.astype(jnp.int32)
    budget = o.budget.astype(jnp.int32)
    tpt = jnp.where(carry.started, carry.time_per_target, budget // jnp.maximum(m, 1))
    switch = (carry.current < 0) | (carry.count > tpt)
    t = params.max_targets
    idx = jnp.arange(t)
    visited = jnp.where(switch & (idx == carry.current), True, carry.visited)
    candidates = o.mask & ~visited
    dist = o.distance
    walls = params.num_walls > 0 and wall_paths.has_map(o)
    if walls:
        _, paths = wall_paths.plan(o, params)
        # nearest by path; a target with no path ranks after every reachable one
        dist = jnp.where(jnp.isfinite(paths.length), paths.length, 1e6 + dist)
    nearest = jnp.argmin(jnp.where(candidates, dist, jnp.inf)).astype(jnp.int32)
    any_left = jnp.any(candidates)
    current = jnp.where(switch, jnp.where(any_left, nearest, -1), carry.current)
    count = jnp.where(switch, 1, carry.count + 1)
    b0 = jnp.where(carry.started, carry.initial_budget, budget)
    new = HandcraftedCarry(jnp.array(True), tpt, current, count, visited, carry.explore, b0)

    c = jnp.maximum(current, 0)
    e = o.heading_error[c]
    d = dist[c]
    stop = params.linear_step
    if walls:
        # steer at the path's first waypoint; at a corner, drive all the way to it
        # (a target with no path, boxed off by walls: face it, look from here, do not
        # push into the wall)
        reachable = jnp.isfinite(paths.length[c])
        direct = paths.direct[c] | ~reachable
        hx = jnp.where(direct, o.dx[c], paths.hop_dx[c])
        hy = jnp.where(direct, o.dy[c], paths.hop_dy[c])
        e = jnp.rad2deg(jnp.arctan2(-hx, hy))
        d = jnp.sqrt(hx**2 + hy**2)
        stop = jnp.where(reachable, jnp.where(direct, params.linear_step, 0.0), jnp.inf)
    turning = jnp.abs(e) > HEADING_TOLERANCE
    w = jnp.where(turning, jnp.clip(e / params.angular_step, -1.0, 1.0), 0.0)
    if params.solid_targets:  # stop at contact with the target; towards a corner, as above
        contact = params.robot_radius + params.target_radius
        if walls:
            gap = jnp.where(direct, d - contact, d)
            limit = jnp.where(reachable, jnp.where(direct, SOLID_GAP, 0.0), jnp.inf)
        else:
            gap, limit = d - contact, SOLID_GAP
        v = jnp.where(~turning & (gap > limit), jnp.minimum(1.0, gap / params.linear_step), 0.0)
    else:
        v = jnp.where(~turning & (d > stop), jnp.minimum(1.0, d / params.linear_step), 0.0)
    has = current >= 0
    v, w = jnp.where(has, v, 0.0), jnp.where(has, w, 0.0)
    if params.known_targets:
        return v, w, new
    return _with_exploration(o, m, v, w, carry, new, any_left, params)


def _with_exploration(o, m, v, w, carry: HandcraftedCarry, new: HandcraftedCarry, any_left,
                      params: SimParams):
    """The exploration of ``known_targets=False`` (module docstring) over the thesis's
    decision ``(v, w, new)``: the first spin comes before any visit (the carry's
    target choice waits for it), later exploration only when no known target is left."""
    known = jnp.sum(o.mask.astype(jnp.int32))
    first_spin = carry.explore < _explore.spin_steps(params)
    exploring = (_explore.still_exploring(known, m, carry.explore, new.initial_budget)
                 & (first_spin | ~any_left))
    ev, ew = _explore.explore_twist(carry.explore, params)
    hold = exploring & first_spin  # the first spin: no target chosen, no count spent
    out = HandcraftedCarry(
        new.started, new.time_per_target, jnp.where(hold, carry.current, new.current),
        jnp.where(hold, carry.count, new.count), jnp.where(hold, carry.visited, new.visited),
        carry.explore + exploring.astype(jnp.int32), new.initial_budget)
    return jnp.where(exploring, ev, v), jnp.where(exploring, ew, w), out


class HandcraftedPolicy(Policy):
    """Visit the nearest unvisited target for floor(B / M) steps each
    (docs/semantics.md section 6)."""

    name = "handcrafted"
    lane_independent = True

    def params_override(self, params: SimParams) -> SimParams:
        """With walls, the map observation (the rule around walls reads it); else as asked."""
        if params.num_walls and params.observation != MAP_OBSERVATION:
            return params.replace(observation=MAP_OBSERVATION)
        return params

    def cache_key(self):
        return (type(self), self.name)

    def init(self, params: SimParams) -> HandcraftedCarry:
        t = params.max_targets
        return HandcraftedCarry(
            started=jnp.array(False),
            time_per_target=jnp.zeros((), jnp.int32),
            current=jnp.array(-1, jnp.int32),
            count=jnp.zeros((), jnp.int32),
            visited=jnp.zeros((t,), bool),
            explore=jnp.zeros((), jnp.int32),
            initial_budget=jnp.zeros((), jnp.int32),
        )

    def act(self, key, obs, carry, state, params):
        v, w, carry = handcrafted_decide(obs, carry, params)
        return twist_or_discrete(v, w, params), carry
