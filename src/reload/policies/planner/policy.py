"""The planner as a policy: :class:`PlannerPolicy`, acting on the observation alone
(the behaviour is described in :mod:`reload.policies.planner`), and its step with
unknown targets (exploration first).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.policies import explore as _explore
from reload.policies.base import Policy, twist_or_discrete, view
from reload.policies.handcrafted import MAP_OBSERVATION
from reload.policies.planner.belief import PlanCarry, init_carry
from reload.policies.planner.decide import act as plan_act
from reload.policies.planner.decide import decide
from reload.policies.planner.tables import PlanConfig, motion
from reload.sim.actions import action_format
from reload.sim.params import SimParams


class ExploreCarry(NamedTuple):
    """The planner's memory with ``known_targets=False``."""

    plan: PlanCarry
    explore: jax.Array  # () int32 exploration steps taken
    initial_budget: jax.Array  # () int32 B, the budget at the first step


def explore_act(obs, carry: ExploreCarry, params: SimParams, cfg: PlanConfig):
    """One step with unknown targets: the planner's decision over the known targets,
    replaced by the exploration pattern's twist while it explores (module docstring).
    While exploring, the planner's goal bookkeeping restarts (so it gives up no goal)
    and its integrated heading follows the turn actually taken."""
    o = view(obs, params)
    tau, s, idx, new = decide(obs, carry.plan, params, cfg)
    b0 = jnp.where(carry.plan.started, carry.initial_budget, o.budget.astype(jnp.int32))
    known = jnp.sum(o.mask.astype(jnp.int32))
    todo = o.mask & ~new.visited
    first_spin = carry.explore < _explore.spin_steps(params)
    exploring = (_explore.still_exploring(known, o.num_targets.astype(jnp.int32), carry.explore,
                                          b0) & (first_spin | ~jnp.any(todo)))
    ev, ew = _explore.explore_twist(carry.explore, params)
    fmt = action_format(params)
    lin, ang = motion(params)
    if fmt.discrete:
        plan_action = idx
    else:
        v = jnp.clip(s / lin, -1.0, 1.0) if lin > 0 else jnp.zeros(())
        w = jnp.clip(tau / ang, -1.0, 1.0) if ang > 0 else jnp.zeros(())
        plan_action = jnp.stack([v, w]).astype(jnp.float32)
    action = jnp.where(exploring, twist_or_discrete(ev, ew, params), plan_action)
    turn = fmt.to_twist(action, params)[1]
    plan = new._replace(heading=jnp.mod(carry.plan.heading + turn, 360.0))
    plan = jax.tree.map(lambda a, b: jnp.where(exploring, a, b),
                        plan._replace(goal=jnp.array(-1, jnp.int32),
                                      best_cost=jnp.array(jnp.inf, jnp.float32),
                                      stall=jnp.zeros((), jnp.int32)), plan)
    return action, ExploreCarry(plan, carry.explore + exploring.astype(jnp.int32), b0)


class PlannerPolicy(Policy):
    """Exact visiting order, approach tables over the true kinematics, facing inference,
    one-step information look-ahead."""

    name = "planner"
    lane_independent = True

    def __init__(self, config: PlanConfig | None = None):
        self.config = config or PlanConfig()

    def cache_key(self):
        return (type(self), self.name, self.config)

    def init(self, params: SimParams) -> PlanCarry | ExploreCarry:
        if params.known_targets:
            return init_carry(params)
        return ExploreCarry(init_carry(params), jnp.zeros((), jnp.int32),
                            jnp.zeros((), jnp.int32))

    def params_override(self, params: SimParams) -> SimParams:
        """With walls, the map observation (the planner reads the walls from it)."""
        if params.num_walls and params.observation != MAP_OBSERVATION:
            return params.replace(observation=MAP_OBSERVATION)
        return params

    def act(self, key, obs, carry, state, params):
        # ``state`` is not read: the planner acts on the observation alone
        if params.known_targets:
            return plan_act(obs, carry, params, self.config)
        return explore_act(obs, carry, params, self.config)

