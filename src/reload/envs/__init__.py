"""Gymnasium front ends of SimpleSim, registered on import.

Registered ids (all options are also ``gymnasium.make`` keyword arguments, see
:class:`reload.sim.params.SimParams`):

* ``reload/SimpleSim-v0``: continuous twist, relative observation (the thesis's
  final design).
* ``reload/SimpleSimDiscrete-v0``: the 5-action discrete variant (DQN).
* ``reload/SimpleSimAbsolute-v0``: absolute (world-frame) observation, the
  thesis's ablation.

Each id's ``spec.max_episode_steps`` is the default ``max_budget`` (400), so
``gymnasium.make`` wraps it in a ``TimeLimit`` that the budget always beats; with
a larger ``max_budget`` pass ``max_episode_steps`` too (a clear error says so).
The envs also give ``get_keys_to_action`` for ``gymnasium.utils.play.play``.

Each id also has a vector entry point: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` gives a :class:`SimpleSimVectorEnv`.
"""

from gymnasium.envs.registration import register, registry

from reload.envs.gym_env import (
    EpisodeEndedError,
    ForkError,
    SimpleSimEnv,
    SimpleSimVectorEnv,
    make_params,
)
from reload.envs.spaces import ActionError
from reload.sim.params import SimParams

ENV_IDS = {
    "reload/SimpleSim-v0": {},
    "reload/SimpleSimDiscrete-v0": {"action": "discrete"},
    "reload/SimpleSimAbsolute-v0": {"observation": "absolute"},
}


def register_envs() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point="reload.envs.gym_env:SimpleSimEnv",
            vector_entry_point="reload.envs.gym_env:SimpleSimVectorEnv",
            kwargs=dict(kwargs),
            max_episode_steps=SimParams().max_budget,
            disable_env_checker=False,
        )


register_envs()

__all__ = ["ENV_IDS", "ActionError", "EpisodeEndedError", "ForkError", "SimpleSimEnv",
           "SimpleSimVectorEnv", "make_params", "register_envs"]
