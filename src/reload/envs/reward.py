"""Training rewards: the thesis's, or the same returns paid when they are earned.

The thesis pays every step the *level* R_t = 10/M sum_m (1 - Hbar_m)
(docs/semantics.md section 4), so a good look taken at step s is paid again at
every later step of the episode.
Writing R_t = sum_{s<=t} (R_s - R_{s-1}), with R_0 = 0 (nothing seen yet), gives

    sum_{t=1..B} R_t = sum_{s=1..B} (R_s - R_{s-1}) * (B - s + 1),

so paying each *change* of the level at once, times the number of steps it
will be paid for (the budget left after the step, plus one), gives every
episode exactly the same (undiscounted) return. A discounted learner then sees
the whole value of a look, good or bad, when it takes it, instead of about
1 / (1 - gamma) steps of it; a distant look that drags a well-seen target's
mean entropy up is paid for at once, as the loss it is.

``reward: redistributed`` in a training config's ``env`` section selects it
(for the rejax backend through :class:`reload.envs.gymnax_env.SimpleSimGymnax`,
for sb3 through :class:`RedistributedReward`). Evaluation, training curves and
every reported figure use the thesis's reward.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from reload.sim.observations import observation_format

REWARDS = ("thesis", "redistributed")


def redistribute(level: Any, previous: Any, budget_left: Any) -> Any:
    """The redistributed reward of one step: ``(level - previous) * (budget_left + 1)``,
    ``level`` and ``previous`` the thesis rewards after and before the step (0
    before the first step), ``budget_left`` counted after it. JAX arrays (an
    int32 budget gives float32) or Python numbers alike."""
    return (level - previous) * (budget_left + 1.0)


class RedistributedReward(gym.Wrapper):
    """A Gymnasium SimpleSim env (raw observation) paying the redistributed reward;
    ``info["thesis_reward"]`` keeps the original. Wrap it before any observation
    transform (the budget is read from the raw observation by its format)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._level = 0.0
        params = env.unwrapped.params
        self._budget_of = observation_format(params).budget

    def reset(self, **kwargs: Any):
        self._level = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        shaped = redistribute(float(reward), self._level, float(self._budget_of(obs)))
        self._level = float(reward)
        info = dict(info, thesis_reward=float(reward))
        return obs, shaped, terminated, truncated, info
