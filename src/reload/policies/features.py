"""What a network reads of an observation: the scaled vector (``"raw"``) and, for
the relative formats, fixed functions of it (``"polar"``, ``"near"``).

An observation format (:mod:`reload.sim.observations`) says what the agent
observes; this module says what a trained policy's network is fed, a training
concern, so it lives beside the networks. Each feature set is looked up by the
format's class (its nearest registered base class, so a subclass of
:class:`~reload.sim.observations.RelativeObservation` gets the relative
features); a format with none registered supports ``"raw"`` only, its
``normalize`` (the observation over the format's ``scale``).
``register_features(FormatClass, sets, size, compute)`` adds a format's own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from reload.sim.map_obs import MapImage
from reload.sim.observations import (
    MapObservation,
    ObservationFormat,
    RaysObservation,
    RelativeCountsObservation,
    RelativeObservation,
    known_slots,
    observation_format,
)

Array = jax.Array

#: Network-input feature sets.
FEATURES = ("raw", "polar", "near")
NEAR_SCALE = 25.0  # units: a target radius


class FeatureSet(NamedTuple):
    """The feature sets one kind of format supports: their names, the width of
    each (``size(fmt, params, features)``) and the input itself
    (``compute(fmt, obs, params, features)``, for one raw observation)."""

    sets: tuple[str, ...]
    size: Callable[[Any, Any, str], int]
    compute: Callable[[Any, Array, Any, str], Array]


def _raw_size(fmt, params, features):
    return fmt.size(params)


def _raw(fmt, obs, params, features):
    return fmt.normalize(obs, params)


RAW = FeatureSet(("raw",), _raw_size, _raw)
_BY_CLASS: dict[type, FeatureSet] = {}


def register_features(cls: type, sets: tuple[str, ...], size: Callable, compute: Callable
                      ) -> FeatureSet:
    """Make the formats of class ``cls`` (and of its subclasses without their own)
    support the feature sets ``sets`` (``"raw"`` among them)."""
    if not isinstance(cls, type):
        raise TypeError("register_features needs a class (an observation format's, or a mixin's)")
    unknown = [s for s in sets if s not in FEATURES]
    if "raw" not in sets or unknown:
        raise ValueError(f"register_features: sets must include 'raw' and be among {FEATURES}")
    _BY_CLASS[cls] = fs = FeatureSet(tuple(sets), size, compute)
    return fs


def feature_set(fmt: ObservationFormat) -> FeatureSet:
    """The :class:`FeatureSet` of a format: its class's, or its nearest base's, or raw."""
    for cls in type(fmt).__mro__:
        if cls in _BY_CLASS:
            return _BY_CLASS[cls]
    return RAW


def check_features(fmt: ObservationFormat, features: str) -> None:
    """Raise ``ValueError`` unless ``fmt`` supports the feature set ``features``."""
    if features not in FEATURES:
        raise ValueError(f"features={features!r}: must be one of {FEATURES}")
    sets = feature_set(fmt).sets
    if features not in sets:
        raise ValueError(f"features={features!r} needs the relative observation (the "
                         f"{fmt.name!r} observation supports {list(sets)}; "
                         "the absolute ablation must not be given body-frame features)")


def feature_size(params: Any, features: str = "raw") -> int:
    """Width of the network input of ``params``'s observation format."""
    fmt = observation_format(params)
    check_features(fmt, features)
    return feature_set(fmt).size(fmt, params, features)


def obs_features(obs: Array, params: Any, features: str = "raw") -> Array:
    """The network input for one raw observation of ``params``'s format."""
    fmt = observation_format(params)
    check_features(fmt, features)
    return feature_set(fmt).compute(fmt, obs, params, features)


# --- the built-in formats' features ------------------------------------------------
_RELATIVE = RelativeObservation()
_COUNTS = RelativeCountsObservation()


def _relative_size(fmt, params, features):
    extra = {"raw": 0, "polar": 4, "near": 7}[features]
    return fmt.size(params) + extra * params.max_targets


def _relative(fmt, obs, params, features):
    """``"polar"`` adds, per slot, the distance / diagonal, the cosine and sine of
    the bearing off the heading and whether the target is in the FOV; ``"near"``
    adds also exp(-d / 25), tanh(dx / 25), tanh(dy / 25) (fine resolution close to a
    target). Every extra number is a fixed function of the observation itself, 0
    in unused slots."""
    x = fmt.normalize(obs, params)
    if features == "raw":
        return x
    t = params.max_targets
    dx, dy = obs[2 : 2 + t], obs[2 + t : 2 + 2 * t]
    mask = known_slots(jnp.arange(t) < obs[1], dx, dy, obs[2 + 2 * t : 2 + 3 * t],
                       params).astype(jnp.float32)
    dist = jnp.sqrt(dx**2 + dy**2)
    safe = jnp.maximum(dist, 1e-6)
    cos_b, sin_b = dy / safe, -dx / safe  # bearing measured counter-clockwise (left +)
    in_view = ((jnp.abs(jnp.arctan2(-dx, dy)) <= jnp.deg2rad(0.5 * params.fov))
               & (dist >= params.under_robot_eps))  # semantics §3: not what it stands on
    extra = [dist / params.diagonal, cos_b, sin_b, in_view.astype(jnp.float32)]
    if features == "near":
        extra += [jnp.exp(-dist / NEAR_SCALE), jnp.tanh(dx / NEAR_SCALE),
                  jnp.tanh(dy / NEAR_SCALE)]
    return jnp.concatenate([x] + [e * mask for e in extra])


def _counts_size(fmt, params, features):
    return _relative_size(_RELATIVE, params, features) + params.max_targets


def _counts(fmt, obs, params, features):
    """The relative features, then the counts over ``max_budget``."""
    base = _relative(_RELATIVE, obs[: _RELATIVE.size(params)], params, features)
    t = params.max_targets
    return jnp.concatenate([base, obs[2 + 3 * t :] / float(params.max_budget)])


def _rays_size(fmt, params, features):
    return _counts_size(_COUNTS, params, features) + fmt.num_rays


def _rays(fmt, obs, params, features):
    """The relative+counts features, then the rays over the diagonal."""
    b = _COUNTS.size(params)
    base = _counts(_COUNTS, obs[:b], params, features)
    return jnp.concatenate([base, obs[b : b + fmt.num_rays] / float(params.diagonal)])


def _map(fmt, obs, params, features):
    """The rays format's features (the map is for planners)."""
    return _rays(fmt, obs[: RaysObservation.size(fmt, params)], params, features)


register_features(RelativeObservation, FEATURES, _relative_size, _relative)
register_features(RelativeCountsObservation, FEATURES, _counts_size, _counts)
register_features(RaysObservation, FEATURES, _rays_size, _rays)
register_features(MapObservation, FEATURES, _rays_size, _map)
register_features(MapImage, ("raw",), _raw_size, _raw)  # the map images: raw only
