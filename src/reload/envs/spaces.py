"""Observation and action formats as pluggable pieces.

Each format is a name in :data:`OBSERVATION_FORMATS` / :data:`ACTION_FORMATS`
mapping to a function that builds its Gymnasium space from
:class:`~reload.sim.params.SimParams`, and a validator for actions coming in
from Python. The JAX side of each format lives in :mod:`reload.sim.core`
(``observe`` and ``action_to_twist``), selected by ``params.observation`` and
``params.action``.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from reload.sim.params import SimParams


class ActionError(ValueError):
    """An action given to a SimpleSim front end is malformed."""


def relative_space(p: SimParams) -> spaces.Box:
    t, d = p.max_targets, p.diagonal
    low = np.concatenate([[0.0, 0.0], np.full(2 * t, -d), np.zeros(t)]).astype(np.float32)
    high = np.concatenate(
        [[p.max_budget, p.max_targets], np.full(2 * t, d), np.ones(t)]
    ).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def absolute_space(p: SimParams) -> spaces.Box:
    t, w = p.max_targets, p.world_size
    low = np.zeros(5 + 3 * t, np.float32)
    high = np.concatenate(
        [[p.max_budget, p.max_targets, w, w, 360.0], np.full(2 * t, w), np.ones(t)]
    ).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def continuous_space(p: SimParams) -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def discrete_space(p: SimParams) -> spaces.Discrete:
    return spaces.Discrete(5)


OBSERVATION_FORMATS = {"relative": relative_space, "absolute": absolute_space}
ACTION_FORMATS = {"continuous": continuous_space, "discrete": discrete_space}


def observation_space(p: SimParams) -> spaces.Box:
    return OBSERVATION_FORMATS[p.observation](p)


def action_space(p: SimParams) -> spaces.Space:
    return ACTION_FORMATS[p.action](p)


def validate_actions(action, p: SimParams, batch: int | None = None, where: str = "action"):
    """Check and clip actions from Python; returns a NumPy array ready for the core.

    Continuous actions must be finite real numbers of shape (2,) (or (batch, 2));
    finite values outside [-1, 1] are clipped. Discrete actions must be integers in
    [0, 4] of shape () (or (batch,)). Anything else raises :class:`ActionError`.
    """
    a = np.asarray(action)
    if p.action == "continuous":
        if batch is None and a.shape == (2,) and a.dtype.kind in "fiu":
            # fast path for one twist (the single env's hot path): plain floats
            # are several times cheaper than NumPy ufuncs on two numbers
            v, w = float(a[0]), float(a[1])
            if not (math.isfinite(v) and math.isfinite(w)):
                raise ActionError(f"{where}: actions must be finite, got {[v, w]}")
            return np.array([min(1.0, max(-1.0, v)), min(1.0, max(-1.0, w))], np.float32)
        want = (2,) if batch is None else (batch, 2)
        if a.shape != want:
            raise ActionError(f"{where}: expected shape {want} for a continuous twist (v, w), "
                              f"got shape {a.shape}")
        if a.dtype.kind not in "fiu":
            raise ActionError(f"{where}: expected a real-valued (float) array, got dtype {a.dtype}")
        if not np.isfinite(a).all():
            raise ActionError(f"{where}: actions must be finite, got {a.tolist()}")
        return np.clip(a, -1.0, 1.0).astype(np.float32)
    want = () if batch is None else (batch,)
    if a.shape != want and not (batch is None and a.shape == (1,)):
        raise ActionError(f"{where}: expected shape {want} for a discrete action, got {a.shape}")
    if a.dtype.kind not in "iu":
        if a.dtype.kind == "f" and np.isfinite(a).all() and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise ActionError(f"{where}: expected an integer action in [0, 4], got {a.tolist()} "
                              f"(dtype {a.dtype})")
    if np.any((a < 0) | (a > 4)):
        raise ActionError(f"{where}: discrete actions must be in [0, 4], got {a.tolist()}")
    return a.reshape(want).astype(np.int32)
