"""The simulator's parts, by name: observation and action formats, detectors and
world generators.

``SimParams.observation``, ``.action``, ``.detector`` and ``.generator`` each name
a part registered here. The built-in parts are listed as ``"module:attribute"``
strings and imported the first time they are looked up (as
:func:`reload.policies.get_policy` does with policies), so that this module
imports nothing, the core can look parts up, and the parts' modules can build on
the core. Register your own with :func:`register` (or the ``register_*``
helpers of :mod:`reload.sim.observations`, :mod:`reload.sim.actions`,
:mod:`reload.sim.detectors` and :mod:`reload.sim.generators`); a part is an
instance of the kind's base class, stateless, with a ``name``.
"""

from __future__ import annotations

import importlib
from typing import Any

KINDS = ("observation", "action", "detector", "generator")

_PARTS: dict[str, dict[str, Any]] = {
    "observation": {"relative": "reload.sim.observations:RelativeObservation",
                    "absolute": "reload.sim.observations:AbsoluteObservation",
                    "relative+counts": "reload.sim.observations:RelativeCountsObservation",
                    "relative+counts+rays": "reload.sim.observations:RaysObservation",
                    "relative+counts+map": "reload.sim.observations:MapObservation",
                    "map": "reload.sim.map_obs:MapObservation",
                    "map+counts": "reload.sim.map_obs:MapCountsObservation"},
    "action": {"continuous": "reload.sim.actions:ContinuousAction",
               "discrete": "reload.sim.actions:DiscreteAction"},
    "detector": {"formula": "reload.sim.detectors:FormulaDetector",
                 "learned": "reload.sim.learned:LearnedDetector",
                 "frames": "reload.sim.frames_detector:FramesDetector"},
    "generator": {"uniform": "reload.sim.generators:UniformGenerator"},
}


#: Names resolved on first use: a name starting with a prefix is handed to the
#: ``"module:function"`` listed for it, which returns the part (then registered under
#: that name). ``"scenario:NAME[,NAME...]"`` is a generator drawing from scenario files
#: (:mod:`reload.sim.scenarios`); ``"yolo:PATH"`` is an ultralytics YOLO detector
#: with that weights file (:mod:`reload.sim.yolo`); ``"learned:PATH"`` the learned
#: detector with the weights ``reload detector train`` wrote (:mod:`reload.sim.learned`);
#: ``"frames:PATH"`` the box detector on camera frames with that weights file
#: (:mod:`reload.sim.frames_detector`); ``"yolo-frames:PATH"`` a YOLO model on those
#: frames (:mod:`reload.sim.yolo`).
_RESOLVERS: dict[str, dict[str, str]] = {
    "generator": {"scenario:": "reload.sim.scenarios:resolve"},
    "detector": {"yolo:": "reload.sim.yolo:resolve", "learned:": "reload.sim.learned:resolve",
                 "frames:": "reload.sim.frames_detector:resolve",
                 "yolo-frames:": "reload.sim.yolo:resolve_frames"},
}


class UnknownPart(KeyError):
    """No part of that kind is registered under that name."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


def names(kind: str) -> tuple[str, ...]:
    """The registered names of ``kind`` ("observation", "action", "detector", "generator")."""
    return tuple(_PARTS[kind])


def resolvable(kind: str, name: str) -> bool:
    """Whether ``name`` is a registered ``kind`` or one a resolver makes on first use
    (resolving it; its errors, such as a bad scenario file, propagate)."""
    if name in _PARTS[kind]:
        return True
    if any(name.startswith(p) for p in _RESOLVERS.get(kind, {})):
        get(kind, name)
        return True
    return False


def register(kind: str, part: Any) -> Any:
    """Register ``part`` (an instance with a ``name``) as a ``kind``."""
    if kind not in _PARTS:
        raise ValueError(f"register: kind {kind!r} must be one of {KINDS}")
    name = getattr(part, "name", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"register: a {kind} part needs a non-empty string `name`")
    _PARTS[kind][name] = part
    return part


def get(kind: str, name: str) -> Any:
    """The ``kind`` part registered as ``name`` (built-ins are imported on first use)."""
    table = _PARTS[kind]
    for prefix, target in _RESOLVERS.get(kind, {}).items():
        if name not in table and name.startswith(prefix):
            mod, attr = target.split(":")
            part = getattr(importlib.import_module(mod), attr)(name)
            table[name] = part
    if name not in table:
        raise UnknownPart(f"unknown {kind} {name!r}: registered {kind}s are {sorted(table)}")
    part = table[name]
    if isinstance(part, str):
        mod, attr = part.split(":")
        part = table[name] = getattr(importlib.import_module(mod), attr)()
    return part


def observation_format(params: Any) -> Any:
    """The :class:`~reload.sim.observations.ObservationFormat` of ``params`` (or of a name)."""
    return get("observation", params if isinstance(params, str) else params.observation)


def action_format(params: Any) -> Any:
    """The :class:`~reload.sim.actions.ActionFormat` of ``params`` (or of a name)."""
    return get("action", params if isinstance(params, str) else params.action)


def detector_of(params: Any) -> Any:
    """The :class:`~reload.sim.detectors.Detector` of ``params``."""
    return get("detector", params.detector)


def generator_of(params: Any) -> Any:
    """The :class:`~reload.sim.generators.Generator` of ``params``."""
    return get("generator", params.generator)
