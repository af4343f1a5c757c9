"""Gymnasium front ends of SimpleSim, registered on import.

Registered ids (all options are also ``gymnasium.make`` keyword arguments, see
:class:`reload.sim.params.SimParams`):

* ``reload/SimpleSim-v0``: continuous twist, relative observation (the thesis's
  final design).
* ``reload/SimpleSimDiscrete-v0``: the 5-action discrete variant (DQN).
* ``reload/SimpleSimAbsolute-v0``: absolute (world-frame) observation, the
  thesis's ablation.

Each id also has a vector entry point: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` gives a :class:`SimpleSimVectorEnv`.
"""

from gymnasium.envs.registration import register, registry

from reload.envs.gym_env import SimpleSimEnv, SimpleSimVectorEnv, make_params
from reload.envs.spaces import ActionError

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
            disable_env_checker=False,
        )


register_envs()

__all__ = ["ENV_IDS", "ActionError", "SimpleSimEnv", "SimpleSimVectorEnv", "make_params",
           "register_envs"]
