"""Gymnasium spaces and action checks of the env's formats.

Each is its format's (:mod:`reload.sim.observations` and :mod:`reload.sim.actions`), looked up by
``params.observation`` / ``params.action``; this module only names them for the
Gymnasium fronts.
"""

from __future__ import annotations

from gymnasium import spaces

from reload.sim.actions import ActionError, action_format
from reload.sim.observations import observation_format
from reload.sim.params import SimParams

__all__ = ["ActionError", "action_checker", "action_space", "observation_space",
           "validate_actions"]


def observation_space(p: SimParams) -> spaces.Box:
    return observation_format(p).space(p)


def action_space(p: SimParams) -> spaces.Space:
    return action_format(p).space(p)


def validate_actions(action, p: SimParams, batch: int | None = None, where: str = "action"):
    """Check and clip actions from Python (:meth:`ActionFormat.validate`): a NumPy
    array ready for the core, or :class:`ActionError` naming ``where``."""
    return action_format(p).validate(action, p, batch=batch, where=where)


def action_checker(p: SimParams, batch: int | None = None, where: str = "action"):
    """:func:`validate_actions` with its format looked up once: ``check(action)``."""
    validate = action_format(p).validate

    def check(action):
        return validate(action, p, batch=batch, where=where)

    return check
