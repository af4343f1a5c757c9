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

from reload.sim import core, registry, stream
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
    proportion to Uniform(0, 1) draws.

    Draws (numerics 2): N per slot, the T noise uniforms first (23 bits, the noise
    by the inverse normal CDF), then T x (N - 1) share uniforms of 16 bits
    (:meth:`coarse_draws`), slot by slot, in class order without the true class.
    :meth:`detect` is the reference; the core steps through :meth:`detect_entropy`,
    which gives the same values (the entropy to float rounding) without building the
    probability vectors unless asked, in a batch-minor layout under ``vmap``."""

    name = "formula"

    def num_draws(self, params):
        return params.max_targets * params.num_classes

    def coarse_draws(self, params):
        """The last T x (N - 1) of the draws, the class shares, have 16 bits."""
        return params.max_targets * (params.num_classes - 1)

    def detect(self, u, state, geom, params):
        t, n = params.max_targets, params.num_classes
        c = core.true_class_confidence(geom.distance, geom.alpha, params)
        c = jnp.clip(c + params.noise_std * jax.scipy.special.ndtri(u[:t]), 0.0, 1.0)
        s = u[t:].reshape(t, n - 1)
        probs = _place_shares(c, s / jnp.sum(s, axis=-1, keepdims=True), state.target_class,
                              n)
        return probs, c

    def detect_entropy(self, key, state, geom, params, with_probs=True):
        """``(probs or None, c, entropy)`` of :meth:`detect` on the draws of the stream
        key ``key`` (``core.step_uniforms``), each row's entropy from its shares
        (:func:`formula_lanes`). Under ``vmap`` (a ``custom_vmap``) the work is laid
        out with the batch as the last axis, the one that vectorises; a further
        ``vmap`` (the trainers' seeds) batches that code as it is."""
        c0 = core.true_class_confidence(geom.distance, geom.alpha, params)

        @jax.custom_batching.custom_vmap
        def lanes(key, c0):
            return formula_lanes(key, c0, params)

        @lanes.def_vmap
        def _batch_last(axis_size, in_batched, key, c0):
            args = [a if b else jnp.broadcast_to(a, (axis_size,) + a.shape)
                    for a, b in zip((key, c0), in_batched, strict=True)]
            out = formula_lanes(*[jnp.moveaxis(a, 0, -1) for a in args], params)
            out = jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), out)
            return out, jax.tree.map(lambda _: True, out)

        key = stream.raw_key(key)
        c, h, total = lanes(key, c0)
        if not with_probs:
            return None, c, h
        # the vectors in the caller's layout, their shares drawn again: under vmap
        # (batch, T, N), elementwise, fused into the prob_sum update (cheaper than
        # moving a batch-minor (T, N, batch) array)
        s = _shares(stream.words(key, stream.FIRST_DRAW, _num_words(params)), params)
        return _place_shares(c, s / total[:, None], state.target_class,
                             params.num_classes), c, h


def _place_shares(c: Array, share: Array, cls: Array, n: int) -> Array:
    """``(T, N)`` probability vectors: ``c`` on the true class ``cls`` and
    ``(1 - c) share`` on the others, in class order, from the normalised shares
    ``share`` ``(T, N - 1)`` of the classes other than the true one."""
    j = jnp.arange(n)[None, :]
    true = cls[:, None]
    pad = jnp.zeros_like(share[:, :1])
    below = jnp.concatenate([share, pad], axis=1)  # class j < true: share j
    above = jnp.concatenate([pad, share], axis=1)  # class j > true: share j - 1
    other = jnp.where(j < true, below, above)
    return jnp.where(j == true, c[:, None], (1.0 - c)[:, None] * other)


def _num_words(params: SimParams) -> int:
    t, n = params.max_targets, params.num_classes
    return stream.num_words(t, t * (n - 1))


def _shares(w: Array, params: SimParams) -> Array:
    """The ``(T, N - 1, *batch)`` share uniforms of a step's words ``(words, *batch)``."""
    t, n = params.max_targets, params.num_classes
    return stream.halves_to_uniform(w[t:])[: t * (n - 1)].reshape((t, n - 1) + w.shape[1:])


def formula_lanes(key: Array, c0: Array, params: SimParams) -> tuple[Array, Array, Array]:
    """The formula detector on the stream key ``key`` (``(2, *batch)``) and the
    noiseless confidences ``c0`` (``(T, *batch)``), with any batch in the trailing
    axes: ``(c, entropy, S)``, each ``(T, *batch)``, ``S`` the sum of each row's
    shares (which skip the true class by their order, whichever it is).

    The entropy of ``p = (c, (1 - c) s_k / S)`` (shares ``s_k``, ``S = sum s_k``,
    ``Q = sum s_k log s_k``) is, in nats,
    ``-[c log c + (1 - c) log(1 - c) + (1 - c) (Q / S - log S)]``: two sums over the
    shares and no vector."""
    t, n = params.max_targets, params.num_classes
    tail = (1,) * (c0.ndim - 1)
    nw = _num_words(params)
    ctr = jnp.arange(stream.FIRST_DRAW, stream.FIRST_DRAW + nw,
                     dtype=jnp.uint32).reshape((nw,) + tail)
    w = stream.hash_words(key[0], key[1], ctr)  # (words, *batch)
    noise = jax.scipy.special.ndtri(stream.bits_to_uniform(w[:t]))
    c = jnp.clip(c0 + params.noise_std * noise, 0.0, 1.0)
    s = _shares(w, params)
    total = jnp.sum(s, axis=1)
    q = jnp.sum(s * jnp.log(s), axis=1)  # s > 0: the shares are never 0
    xlogx = jax.scipy.special.xlogy
    nats = xlogx(c, c) + xlogx(1.0 - c, 1.0 - c) + (1.0 - c) * (q / total - jnp.log(total))
    return c, -nats / jnp.log(float(n)), total


def register_detector(detector: Detector) -> Detector:
    """Make ``SimParams(detector=detector.name)`` select ``detector``."""
    if not isinstance(detector, Detector):
        raise TypeError("register_detector needs a Detector instance")
    return registry.register("detector", detector)


detector_of = registry.detector_of
