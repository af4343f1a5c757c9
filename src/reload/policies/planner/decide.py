"""One planner step: memory, goal, candidates, their looks and the goal's cost,
then the best candidate as an action in the env's format.
"""

from __future__ import annotations

import jax.numpy as jnp

from reload.policies import wall_paths
from reload.policies.base import view
from reload.policies.planner.belief import PlanCarry, update_memory
from reload.policies.planner.goal import choose_goal, goal_cost
from reload.policies.planner.looks import look_values
from reload.policies.planner.moves import candidates, predict
from reload.policies.planner.tables import PlanConfig, motion
from reload.sim import core
from reload.sim.actions import action_format
from reload.sim.params import SimParams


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
    if params.num_walls and wall_paths.has_map(o):  # plan around the walls
        gr, paths = wall_paths.plan(o, params)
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
    lin, ang = motion(params)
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
    lin, ang = motion(params)
    v = jnp.clip(s / lin, -1.0, 1.0) if lin > 0 else jnp.zeros(())
    w = jnp.clip(tau / ang, -1.0, 1.0) if ang > 0 else jnp.zeros(())
    return jnp.stack([v, w]).astype(jnp.float32), new
