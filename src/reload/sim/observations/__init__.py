"""Observation formats: one class each, chosen by ``SimParams.observation``.

Everything that reads an observation vector goes through its format, never
through the layout itself. A format (:class:`ObservationFormat`) gives its
``size``, ``observe`` (state -> vector, in the core), ``decode`` (vector ->
:class:`ObsView`, what the baselines read), ``bounds`` / ``space`` (the
Gymnasium space) and ``scale`` (the fixed divisor of the network input; what a
network reads beyond that is :mod:`reload.policies.features`).

A new format is one new subclass plus ``register_observation_format(MyFormat())``;
``SimParams(observation="my-format")`` then selects it everywhere. The formats
sit beside the core because the core's ``observe`` is theirs; the Gymnasium
spaces are built from their bounds, importing Gymnasium only when asked. The
built-in ones: :mod:`~reload.sim.observations.vector` (``relative``, ``absolute``,
``relative+counts``), :mod:`~reload.sim.observations.rays`
(``relative+counts+rays``), :mod:`~reload.sim.observations.map`
(``relative+counts+map``), and the map images of :mod:`reload.sim.map_obs`.
"""

from reload.sim.observations.base import (
    ObservationFormat,
    ObsView,
    known_slots,
    observation_format,
    register_observation_format,
)
from reload.sim.observations.map import MapObservation
from reload.sim.observations.rays import NUM_RAYS, RaysObservation, ray_angles, ray_ranges
from reload.sim.observations.vector import (
    AbsoluteObservation,
    RelativeCountsObservation,
    RelativeObservation,
)

__all__ = ["NUM_RAYS", "AbsoluteObservation", "MapObservation", "ObsView",
           "ObservationFormat", "RaysObservation", "RelativeCountsObservation",
           "RelativeObservation", "known_slots", "observation_format", "ray_angles",
           "ray_ranges", "register_observation_format"]
