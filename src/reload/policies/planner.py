"""The information-aware planner (issue 7): acts on the observation alone.

It reads only what the agent observes (:func:`reload.policies.base.view`): the
targets' body-frame offsets, their mean entropies Hbar_m, the remaining budget
R and the number of targets M. It keeps a small memory (:class:`PlanCarry`):
which targets it has looked at from close range ("visited"), how many
observations each has had (n_m), its current goal, and a stall counter.

What pays (SPEC sections 3 and 4). The reward of every step is
10/M * sum_m (1 - Hbar_m), and Hbar_m is the mean entropy over *all* of m's
observations. So (a) a target seen early pays on every remaining step,
(b) one close observation is worth far more than many distant ones: the
detector's confidence is 0.8 exp(-3 d / D) + 0.2 (1 - alpha / 180), so only
d ~ 0 gives low entropy, and (c) a distant look at a target, once taken, drags
its mean up for the rest of the episode. The robot may drive over a target;
on top of it (d < ``under_robot_eps``) the target is in view at any heading.
The planner's model of one observation is the expected entropy E[H](d) with
the viewing angle averaged out (the facing direction is not observed),
computed from the detector's definition (:func:`_plan.entropy_tables`).

Each step:

1. **Book-keeping.** A target whose Hbar changed, or that lies clearly inside
   the FOV, was observed by the last step; observed from within 1 unit, it is
   visited.
2. **Visiting order.** Among all permutations of the unvisited targets (a
   constant table, 120 rows for 5 targets), pick the one that maximises
   sum_k max(R - t_k, 0) * (1 - E[H](0)), t_k the estimated arrival step
   (drive length / (20 cos 16 deg) plus in-place turning beyond 20 deg a step
   plus one step a visit). This is an exact orienteering/min-latency search:
   targets that cannot be reached within the budget add nothing. The first
   target of that order is the goal, kept until it is visited. When every
   target is visited (or none can be reached) the goal is the visited target
   whose mean a close look would improve most,
   (Hbar_m - E[H](0)) * (R - t_m) / (n_m + 1), or none if no look pays.
3. **One-step look-ahead over candidate twists**: 41 turns in [-20, 20] deg x
   9 drives in [0, 20] units, plus the exact landing on the goal (turn by its
   bearing, drive its distance) when it is within one step. Each candidate is
   scored by predicting the pose it leads to and summing

   * *what it would observe*: for a visited target, R * (Hbar - h') / (n + 1)
     (the exact expected change of its mean, over the rest of the episode);
     for a target still to be visited, the gain until its planned visit minus
     the loss after it: a look now dilutes the later close looks (assumed 3),
     t_k * (Hbar - Hbar') - (R - t_k) * (mean with the look - mean without).
     Dwelling on a target just landed on, and leaving it once another look
     no longer pays, come out of the same term.
   * *the way to the goal*: the estimated steps to land on it, times the value
     lost per step of delay (the sum of 1 - E[H](0) over the targets the order
     reaches in time). The estimate keeps the goal just outside the FOV
     (bearing 16..60 deg on one side, a pursuit curve about 4% longer than the
     straight line) and turns the rest of the way on the last step, so the
     goal's first observation is from on top of it. Turning towards the goal
     on either side is charged for what the sweep would bring into view (the
     FOV is 30 deg and a turn is at most 20 deg a step, so a sweep cannot jump
     over a target).

   The best-scoring candidate is the action.
4. **Facing inference.** The entropy of m's newest look is
   (n+1) Hbar_new - n Hbar_old; its expected value E[H](d, alpha) depends on
   the viewing angle, hence on m's unobserved facing. The planner integrates
   its own turns into a heading relative to its first one, and keeps, per
   target, a Gaussian log-likelihood (std 0.12) of 24 facing hypotheses. On top
   of a target, the look at each candidate turn is predicted with the
   posterior over that target's facing, so the dwell turns in place to face
   the target and stays there while more looks pay.
5. **Stall guard.** The look-ahead is one step deep, so it can sit still where
   every way forward shows some target from afar. After 4 steps without
   getting closer to the goal (not counting steps spent dwelling), looks stop
   counting against a move until the robot makes progress again; after 8, it
   drives straight at the goal (turn by its bearing, then drive).

The action is the twist (v, w) = (drive / 20, turn / 20), always inside
[-1, 1]^2. With ``action="discrete"`` the candidates are the 5 discrete moves
themselves and the action is their index (exact landing is then impossible;
the planner is valid there but tuned for the continuous twist, and does not
infer facings). Everything is pure JAX: ``act`` is jittable and vmappable, and
1000 evaluation episodes take about 60 s on the shared 2-core machine.

Result (1000 episodes, seed 0): 86.3% of max available, against 55.2% for the
hand-crafted policy (``benchmarks/bench_planner.py``).

Measured and not kept (see docs/planner.md): charging the landing step for
what lies beyond the goal in the landing direction; other dwell guesses,
pursuit offsets, stall lengths and end-game weights (all within noise).
"""

from __future__ import annotations

from reload.policies import _plan
from reload.policies._plan import PlanCarry, PlanConfig
from reload.policies.base import Policy
from reload.sim.params import SimParams


class PlannerPolicy(Policy):
    """Exact visiting order + out-of-view approach + one-step information look-ahead."""

    name = "planner"

    def __init__(self, config: PlanConfig | None = None):
        self.config = config or PlanConfig()

    def init(self, params: SimParams) -> PlanCarry:
        return _plan.init_carry(params)

    def act(self, key, obs, carry, state, params):
        # ``state`` is not read: the planner acts on the observation alone
        return _plan.act(obs, carry, params, self.config)


__all__ = ["PlanCarry", "PlanConfig", "PlannerPolicy"]
