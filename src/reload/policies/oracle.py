"""The oracle (issue 7): the planner, told what the observation hides.

:class:`OraclePolicy` runs the planner of :mod:`reload.policies.planner`
(same visiting order, same out-of-view approach, same one-step look-ahead)
but reads the true :class:`~reload.sim.core.SimState` (``uses_state = True``):

* the targets' **facing directions**: every predicted observation uses the
  exact expected entropy E[H](d, alpha) at the viewing angle the candidate
  move would give, instead of the angle-averaged E[H](d). On top of a target
  it therefore turns in place to face it (alpha = 0, confidence ~1) while it
  dwells, and it values dwelling and revisits against the best achievable
  close look E[H](0, 0);
* the robot's **world pose**, so the look-ahead clamps moves at the world's
  edge exactly as the simulator does (the planner cannot know where the
  edge is).

The classes are known too but do not matter: the entropy does not depend on
which class is true. The detector noise is not known to anyone. So the oracle
bounds what a policy built on this planner's model can reach; it is not a
proof of optimality over all policies (the look-ahead is one step deep).

An optional term steers the approach so that the landing comes from the
target's front (``PlanConfig.front_weight``); measured, it lowers the score
(the one-step look-ahead circles targets), so it is off by default.
"""

from __future__ import annotations

from reload.policies import _plan
from reload.policies._plan import PlanCarry, PlanConfig
from reload.policies.base import Policy
from reload.sim.params import SimParams


class OraclePolicy(Policy):
    """The planner with the targets' true facing directions and the robot's pose."""

    name = "oracle"
    uses_state = True

    def __init__(self, config: PlanConfig | None = None):
        self.config = config or PlanConfig()

    def init(self, params: SimParams) -> PlanCarry:
        return _plan.init_carry(params)

    def act(self, key, obs, carry, state, params):
        facing = state.target_heading - state.robot_heading
        return _plan.act(obs, carry, params, self.config, facing,
                         (state.robot_pos, state.robot_heading))
