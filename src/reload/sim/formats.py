"""The observation and action formats under their names of before the split into
:mod:`reload.sim.observations` and :mod:`reload.sim.actions` (kept so that code
written against ``reload.sim.formats`` still imports; new code imports from
those two modules, and network features from :mod:`reload.policies.features`)."""

from reload.sim.actions import (
    ActionError,
    ActionFormat,
    ContinuousAction,
    DiscreteAction,
    action_format,
    register_action_format,
)
from reload.sim.observations import (
    NUM_RAYS,
    AbsoluteObservation,
    MapObservation,
    ObservationFormat,
    ObsView,
    RaysObservation,
    RelativeCountsObservation,
    RelativeObservation,
    known_slots,
    observation_format,
    ray_angles,
    ray_ranges,
    register_observation_format,
)

__all__ = ["NUM_RAYS", "AbsoluteObservation", "ActionError", "ActionFormat",
           "ContinuousAction", "DiscreteAction", "MapObservation", "ObsView",
           "ObservationFormat", "RaysObservation", "RelativeCountsObservation",
           "RelativeObservation", "action_format", "known_slots", "observation_format",
           "ray_angles", "ray_ranges", "register_action_format", "register_observation_format"]
