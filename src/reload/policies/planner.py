"""The information-aware planner: acts on the observation alone.

It reads only what the agent observes (:func:`reload.policies.base.view`): the
targets' body-frame offsets, their mean entropies Hbar_m, the remaining budget
R and the number of targets M. It keeps a small memory (:class:`PlanCarry`):
each target's number of looks n_m, whether it has been looked at from close
range ("visited"), a posterior over its facing direction, its current goal,
its own heading relative to the first one, and a stall counter.

What pays (docs/semantics.md sections 2-4). The reward of every step is
10/M * sum_m (1 - Hbar_m), and Hbar_m is the mean entropy over *all* of m's
looks, so a target seen early pays on every remaining step, and a distant look,
once taken, drags its mean up for the rest of the episode. The detector's
confidence 0.8 exp(-3 d / D) + 0.2 (1 - alpha / 180) makes the best look one
from close range *and from in front of the target* (alpha ~ 0): the expected
entropy of a look from 2 units is about 0.10 from the front and 0.39 from
behind. A target under the robot is not in view, so the robot must stop just
short of a target, facing it, on the right side of it; it drives along its
heading and only then turns, so where a step ends is fixed by the heading it
starts with.

Each step, in the named stages of :func:`reload.policies._plan.decide`:

1. **Memory.** A target whose Hbar changed, or that lies clearly inside the
   FOV, was observed by the last step (visited if from within 25 units). The
   entropy of its newest look is (n+1) Hbar_new - n Hbar_old; its expected
   value E[H](d, alpha) depends on the unobserved facing, so each look adds a
   Gaussian log-likelihood (std 0.12) to 24 facing hypotheses, kept in the
   frame of the planner's own integrated heading.
2. **Goal.** The next target of the best visiting order of the targets not
   yet visited: an exact search over all permutations (120 for 5 targets; up to
   7 targets; beyond, all 3-target order prefixes, each completed by the target
   reached soonest) of sum_k max(R - t_k, 0) * (1 - E[H]), t_k the estimated arrival step. When
   all are visited, the target whose mean the best look its posterior allows
   would lower most, (Hbar - E[H]_best) * R / (n + 1 + 3), if any look pays.
3. **Candidates**: 10 drives in [-5, 20] units x 21 turns in [-20, 20] deg,
   each predicted exactly (drive along the heading, then turn).
4. **Their looks**: for every target but the goal, what the looks a candidate
   makes are worth: for a visited target R * (Hbar - Hbar'), the exact
   expected change of its mean; for one still to be visited, the gain until its
   planned visit minus the dilution of the close looks to come.
5. **The goal's cost**: if the candidate brings the goal into view, the look's
   price ``look_weight * E[H]`` (in steps); else the cost of the best way to a
   first look from the new pose, read from an approach table
   (:func:`reload.policies._plan.approach_table`): value iteration over the
   exact kinematics in the target's frame, one step costing 1 and the look
   ending it at its price. The table keeps the target out of view until the
   robot is close and, when the facing is known, brings it round to the front.
   Under a spread posterior the cost blends the posterior average of the
   per-facing tables with the unknown-facing table, by how concentrated the
   posterior is (averaging alone would assume the facing known before the look,
   and so would always put the look off).
6. The candidate with the best value (looks minus the value lost per step of
   delay times the goal's cost) is the action. A goal whose cost does not fall
   for 8 steps (the planner cannot see the world's edge) is given up.

So the planner approaches each target with it just outside the FOV, stops a
few units short of it and looks; once every target has had its first close
look, it goes back round to the front of the target whose mean a better look
improves most, as its facing posterior says where the front is.

The action is the twist (v, w) = (drive / 20, turn / 20), always inside
[-1, 1]^2. With ``action="discrete"`` the candidates are the 5 discrete moves
and the action is their index (the approach table then uses those moves).
Everything is pure JAX at act time: ``act`` is jittable and vmappable. The
approach tables are computed once per :class:`SimParams` with NumPy.
Measured figures: docs/results.md and docs/planner.md.

With walls (``num_walls > 0``) the planner runs in the map observation
(``relative+counts+map``; :meth:`PlannerPolicy.params_override` switches to it)
and plans around them: the visiting order and the travel to a hidden goal use
shortest paths around the walls (a visibility graph over the walls' corners,
:mod:`reload.policies._walls`), the look-ahead moves each candidate as the core
does (pushed out of walls, clamped at the edge) and counts no look a wall
blocks. Without walls it is unchanged. docs/world.md has the figures.

Beyond the thesis (docs/scenarios.md):

* ``solid_targets``: the prediction of a move and the approach tables push the
  robot radially out of a target to contact (robot_radius + target_radius), as the
  simulator does, and a close look (a visit, the best look) is one from 2 to 25
  units beyond contact. So the planner stops at contact, in front of the target.
* ``known_targets=False``: the planner plans over the targets it knows and
  explores by coverage (:mod:`reload.policies.explore`). Its model: the targets
  not yet known lie anywhere; the detector's range is unlimited, so a full turn
  in place reveals every target that no wall hides, and a target a wall hides is
  found by moving on along an expanding square spiral in the robot's own frame
  (the observation holds no pose), spinning at each corner. It spins once before
  any visit, and explores again whenever no known target is left to visit,
  until all M are known or half the budget B went into exploring.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.policies import _plan
from reload.policies import explore as _explore
from reload.policies._plan import PlanCarry, PlanConfig
from reload.policies.base import Policy, twist_or_discrete, view
from reload.policies.handcrafted import MAP_OBSERVATION
from reload.sim.formats import action_format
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
    tau, s, idx, new = _plan.decide(obs, carry.plan, params, cfg)
    b0 = jnp.where(carry.plan.started, carry.initial_budget, o.budget.astype(jnp.int32))
    known = jnp.sum(o.mask.astype(jnp.int32))
    todo = o.mask & ~new.visited
    first_spin = carry.explore < _explore.spin_steps(params)
    exploring = (_explore.still_exploring(known, o.num_targets.astype(jnp.int32), carry.explore,
                                          b0) & (first_spin | ~jnp.any(todo)))
    ev, ew = _explore.explore_twist(carry.explore, params)
    fmt = action_format(params)
    lin, ang = _plan._motion(params)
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
            return _plan.init_carry(params)
        return ExploreCarry(_plan.init_carry(params), jnp.zeros((), jnp.int32),
                            jnp.zeros((), jnp.int32))

    def params_override(self, params: SimParams) -> SimParams:
        """With walls, the map observation (the planner reads the walls from it)."""
        if params.num_walls and params.observation != MAP_OBSERVATION:
            return params.replace(observation=MAP_OBSERVATION)
        return params

    def act(self, key, obs, carry, state, params):
        # ``state`` is not read: the planner acts on the observation alone
        if params.known_targets:
            return _plan.act(obs, carry, params, self.config)
        return explore_act(obs, carry, params, self.config)


__all__ = ["ExploreCarry", "PlanCarry", "PlanConfig", "PlannerPolicy"]
