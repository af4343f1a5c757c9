"""Detectors: what the robot's detector reports for each target, as parts.

A :class:`Detector` turns a step's uniforms and the geometry of every target
slot into a probability vector over the classes per slot, and the noisy
confidence on the true class. ``SimParams.detector`` names the one the core
uses (:func:`reload.sim.core.detect`); the default, ``"formula"``, is the
thesis's simulated detector (:class:`FormulaDetector`). A learned detector is
a new subclass registered with :func:`register_detector`, not an edit of
``core.step``::

    class MyDetector(Detector):
        name = "mine"
        def num_draws(self, params): ...
        def detect(self, u, state, geom, params): ...

    register_detector(MyDetector())
    params = SimParams(detector="mine")

Parts are stateless and hashable (a registered instance is looked up by name
at trace time), so ``SimParams`` stays static under ``jit``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from reload.sim import core, registry
from reload.sim.params import SimParams

Array = jax.Array


class Detector:
    """Base class of detectors. Subclasses set ``name`` and implement
    :meth:`num_draws` and :meth:`detect`; a detector that can miss a target in
    view also overrides :meth:`detect_observed`."""

    name: str = ""

    def num_draws(self, params: SimParams) -> int:
        """How many uniforms in (0, 1) one step's detections consume."""
        raise NotImplementedError

    def detect(self, u: Array, state: core.SimState, geom: core.Geometry,
               params: SimParams) -> tuple[Array, Array]:
        """``((T, N) probability vectors, (T,) noisy true-class confidence)`` for every
        target slot, from ``num_draws(params)`` uniforms ``u``. Rows of slots out of
        view may hold anything finite: the core masks them with ``geom.in_fov``."""
        raise NotImplementedError

    def detect_observed(self, u: Array, state: core.SimState, geom: core.Geometry,
                        params: SimParams) -> tuple[Array, Array, Array]:
        """``(probs, c, observed)``: :meth:`detect`'s two arrays and a ``(T,)`` bool
        mask of the slots this step observes. The core counts a slot's step
        (entropy, observation count, probability sum, "in view") where
        ``geom.in_fov & observed`` and the slot is in use. This default observes
        every slot (``observed`` all True), which is what the formula and learned
        detectors do; a box detector that missed a target may say False
        (``SimParams.missed_detection="unobserved"``, :mod:`reload.sim.association`)."""
        probs, c = self.detect(u, state, geom, params)
        return probs, c, jnp.ones(c.shape, bool)


class FormulaDetector(Detector):
    """The thesis's simulated detector (semantics §3): the true-class confidence
    ``(4 exp(-3 d / D) + (1 - alpha / 180)) / 5`` plus Gaussian noise (std
    ``noise_std``), clipped to [0, 1]; the other N - 1 classes share the rest in
    proportion to Uniform(0, 1) draws. N + 1 uniforms per slot: the first
    becomes the noise by the inverse normal CDF."""

    name = "formula"

    def num_draws(self, params):
        return params.max_targets * (params.num_classes + 1)

    def detect(self, u, state, geom, params):
        t, n = params.max_targets, params.num_classes
        u = u.reshape(t, n + 1)
        c = core.true_class_confidence(geom.distance, geom.alpha, params)
        noise = jax.scipy.special.ndtri(u[:, 0])
        c = jnp.clip(c + params.noise_std * noise, 0.0, 1.0)
        # the other N - 1 classes share 1 - c_noisy in proportion to Uniform(0, 1) draws
        s = u[:, 1:]
        onehot = jax.nn.one_hot(state.target_class, n, dtype=jnp.float32)
        s = s * (1.0 - onehot)
        share = s / jnp.maximum(jnp.sum(s, axis=-1, keepdims=True), 1e-12)
        probs = onehot * c[:, None] + share * (1.0 - c)[:, None]
        return probs, c


def register_detector(detector: Detector) -> Detector:
    """Make ``SimParams(detector=detector.name)`` select ``detector``."""
    if not isinstance(detector, Detector):
        raise TypeError("register_detector needs a Detector instance")
    return registry.register("detector", detector)


detector_of = registry.detector_of
