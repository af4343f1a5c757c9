"""The oracle: the planner, told what the observation hides.

:class:`OraclePolicy` runs the planner of :mod:`reload.policies.planner`
(same visiting order, same approach tables, same one-step look-ahead) but reads
the true :class:`~reload.sim.core.SimState` (``uses_state = True``):

* the targets' **facing directions**: its facing posterior is the truth, so
  every predicted look uses the exact E[H](d, alpha) and the approach table of
  the true facing, which brings the robot round to each target's front before
  its first look;
* the robot's **world pose**, so the prediction clamps moves at the world's
  edge exactly as the simulator does (the planner cannot know where it is).

The classes are known too but do not matter: the entropy does not depend on
which class is true. The detector noise is not known to anyone. So the oracle
bounds what a policy built on this planner's model can reach; it is not a
proof of optimality over all policies (the look-ahead is one step deep).
"""

from __future__ import annotations

from reload.policies.base import Policy
from reload.policies.planner.belief import PlanCarry, init_carry
from reload.policies.planner.decide import act as plan_act
from reload.policies.planner.tables import PlanConfig
from reload.sim.params import SimParams


class OraclePolicy(Policy):
    """The planner with the targets' true facing directions and the robot's pose."""

    name = "oracle"
    lane_independent = True
    uses_state = True

    def __init__(self, config: PlanConfig | None = None):
        self.config = config or PlanConfig()

    def cache_key(self):
        return (type(self), self.name, self.config)

    def init(self, params: SimParams) -> PlanCarry:
        return init_carry(params)

    def act(self, key, obs, carry, state, params):
        facing = state.target_heading - state.robot_heading
        return plan_act(obs, carry, params, self.config, facing,
                         (state.robot_pos, state.robot_heading))
