"""The oracle (issue 7): docstring to be completed."""

from __future__ import annotations

from reload.policies import _plan
from reload.policies.base import Policy
from reload.sim.params import SimParams


class OraclePolicy(Policy):
    name = "oracle"
    uses_state = True

    def __init__(self, config: _plan.PlanConfig | None = None):
        self.config = config or _plan.PlanConfig()

    def init(self, params: SimParams) -> _plan.PlanCarry:
        return _plan.init_carry(params)

    def act(self, key, obs, carry, state, params):
        facing = state.target_heading - state.robot_heading
        return _plan.act(obs, carry, params, self.config, facing,
                         (state.robot_pos, state.robot_heading))
