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

import importlib

from gymnasium.envs.registration import register, registry

ENV_IDS = {
    "reload/SimpleSim-v0": {},
    "reload/SimpleSimDiscrete-v0": {"action": "discrete"},
    "reload/SimpleSimAbsolute-v0": {"observation": "absolute"},
}

# SimParams().max_budget, written out so that registering imports no JAX
# (tests/test_cli.py checks that the two agree)
DEFAULT_MAX_BUDGET = 400


def register_envs() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point="reload.envs.gym_env:SimpleSimEnv",
            vector_entry_point="reload.envs.gym_env:SimpleSimVectorEnv",
            kwargs=dict(kwargs),
            max_episode_steps=DEFAULT_MAX_BUDGET,
            disable_env_checker=False,
        )


register_envs()

# the env classes, imported on first use (PEP 562): they pull in JAX
_LAZY = {"EpisodeEndedError": "reload.envs.gym_env", "ForkError": "reload.envs.gym_env",
         "SimpleSimEnv": "reload.envs.gym_env", "SimpleSimVectorEnv": "reload.envs.gym_env",
         "make_params": "reload.envs.gym_env", "ActionError": "reload.envs.spaces"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'reload.envs' has no attribute {name!r}")


__all__ = ["DEFAULT_MAX_BUDGET", "ENV_IDS", "ActionError", "EpisodeEndedError", "ForkError",
           "SimpleSimEnv", "SimpleSimVectorEnv", "make_params", "register_envs"]
