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

Each step, in the named stages of :func:`reload.policies.planner.decide.decide`:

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
   (:func:`reload.policies.planner.approach.approach_table`): value iteration over the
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
:mod:`reload.policies.wall_paths`), the look-ahead moves each candidate as the core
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

The machinery (pure JAX at act time), shared with :mod:`reload.policies.oracle`
(told the targets' true facings), one module per stage:

* :mod:`~reload.policies.planner.tables`: the detector's expected entropy E[H](d, alpha) of one
  look (docs/semantics.md section 3), the visiting orders searched, the motion.
* :mod:`~reload.policies.planner.approach`: the approach table (value iteration, disk cache).
* :mod:`~reload.policies.planner.order`: the visiting order.
* :mod:`~reload.policies.planner.belief`: the memory and the facing posterior.
* :mod:`~reload.policies.planner.goal`: the goal and its cost from each candidate.
* :mod:`~reload.policies.planner.moves`: the candidate moves and their prediction.
* :mod:`~reload.policies.planner.looks`: what the candidates' other looks are worth.
* :mod:`~reload.policies.planner.decide`: one step in those stages.
* :mod:`~reload.policies.planner.policy`: :class:`PlannerPolicy`.

In more detail:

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
* With walls (``num_walls > 0`` and a map observation, :mod:`reload.policies.wall_paths`):
  :func:`plan_order_paths` orders the targets by shortest-path lengths around
  the walls (a visibility graph) instead of straight lines; :func:`predict`
  moves each candidate as the core does (clamped at the world's edge, pushed out
  of walls) and drops the looks a wall blocks; :func:`goal_cost` prices a goal
  that a wall hides from a candidate's new pose by the path around the walls,
  the approach table read at the path's length and at the bearing of its first
  waypoint, plus what the turns at the path's corners add. Without walls none
  of this runs, so the planner is unchanged.
"""

from reload.policies.planner.belief import PlanCarry
from reload.policies.planner.policy import ExploreCarry, PlannerPolicy, explore_act
from reload.policies.planner.tables import PlanConfig

__all__ = ["ExploreCarry", "PlanCarry", "PlanConfig", "PlannerPolicy", "explore_act"]
