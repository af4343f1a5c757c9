"""The information-aware planner (issue 7): docstring to be completed."""

from __future__ import annotations

from reload.policies import _plan
from reload.policies.base import Policy
from reload.sim.params import SimParams


class PlannerPolicy(Policy):
    name = "planner"

    def __init__(self, config: _plan.PlanConfig | None = None):
        self.config = config or _plan.PlanConfig()

    def init(self, params: SimParams) -> _plan.PlanCarry:
        return _plan.init_carry(params)

    def act(self, key, obs, carry, state, params):
        return _plan.act(obs, carry, params, self.config, None)
