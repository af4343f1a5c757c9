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

``reward: redistributed`` in a training config's ``env`` section selects it.
Each reward is a registered part (:class:`Reward`, :func:`register_reward`,
:func:`reward_part`), as the simulator's are: its :meth:`Reward.step_reward` is
what every JAX trainer pays (the gymnax env of the rejax backend, reload's own
PPO, the search policies' returns), its :meth:`Reward.wrap_gym` what the sb3
backend's Gymnasium env pays. Evaluation, training curves and every reported
figure use the thesis's reward.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from reload.sim import core
from reload.sim.observations import observation_format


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


class Reward:
    """A training reward, by ``name``: what one step pays, from the thesis's reward of
    that step (:meth:`step_reward`, pure JAX), and the same for a Gymnasium env
    (:meth:`wrap_gym`)."""

    name: str = ""

    def step_reward(self, reward: Any, before: Any, budget_left: Any, params: Any) -> Any:
        """The pay of a step whose thesis reward is ``reward``, from state ``before``
        (of the step), with ``budget_left`` steps left after it."""
        raise NotImplementedError

    def wrap_gym(self, env: gym.Env) -> gym.Env:
        """A Gymnasium SimpleSim env (raw observation) paying this reward."""
        raise NotImplementedError


class ThesisReward(Reward):
    """The thesis's reward: the level 10/M sum_m (1 - Hbar_m), every step."""

    name = "thesis"

    def step_reward(self, reward, before, budget_left, params):
        return reward

    def wrap_gym(self, env):
        return env


class Redistributed(Reward):
    """The thesis's returns paid when earned (the module docstring)."""

    name = "redistributed"

    def step_reward(self, reward, before, budget_left, params):
        return redistribute(reward, core.reward_level(before, params), budget_left)

    def wrap_gym(self, env):
        return RedistributedReward(env)


#: name -> the registered rewards (``in`` and ``list`` give their names)
REWARDS: dict[str, Reward] = {}


def register_reward(part: Reward) -> Reward:
    """Make ``env: {reward: part.name}`` in a training config select ``part``."""
    if not isinstance(part, Reward) or not part.name:
        raise TypeError("register_reward needs a Reward instance with a name")
    REWARDS[part.name] = part
    return part


def reward_part(name: str) -> Reward:
    """The registered reward ``name`` (``ValueError`` naming the registered ones)."""
    if name not in REWARDS:
        raise ValueError(f"reward={name!r}: must be one of {tuple(REWARDS)}")
    return REWARDS[name]


register_reward(ThesisReward())
register_reward(Redistributed())
