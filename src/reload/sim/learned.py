"""The learned detector: a small CNN classifies the camera's image of each target.

``SimParams(detector="learned")`` selects :class:`LearnedDetector`. At every
step it renders, for every target in view, the image the robot's camera sees of
that target (:mod:`reload.sim.camera`, from the step's uniforms) and takes the
softmax of the classifier's logits (divided by a temperature fitted on
held-out renders) as the slot's probability vector; the true-class confidence
is that vector's entry for the target's class. It runs in the same step
function as the formula detector, under ``jit`` and ``vmap``. Slots out of view
are not rendered (their rows are uniform, and the core masks them): see
:func:`slot_classifier` for how that stays exact under ``vmap``.

The weights are a msgpack file (``flax.serialization``) holding a header and
the network's parameters; the shipped ones are
``reload/pretrained/learned-detector.msgpack``, trained by ``reload detector
train`` (its provenance is the ``.json`` beside it). Another weights file
becomes another detector::

    from reload.sim.detectors import register_detector
    from reload.sim.learned import LearnedDetector
    register_detector(LearnedDetector("my-weights.msgpack", name="learned-mine"))
    params = SimParams(detector="learned-mine")

This module holds the network's definition and the file format, so that the
simulator loads weights without importing training code (layer rule,
docs/architecture.md).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization
from jax.custom_batching import custom_vmap

from reload.sim import camera, core
from reload.sim.detectors import Detector

Array = jax.Array

FORMAT = "reload-detector"
FORMAT_VERSION = 1
#: the shipped weights
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "pretrained" / "learned-detector.msgpack"
DEFAULT_FEATURES = (8, 16, 32)


class DetectorWeightsError(ValueError):
    """A detector weights file is missing, unreadable or does not fit."""


class Classifier(nn.Module):
    """Three 3x3 convolutions (ReLU, 2x2 average pooling after each), a hidden
    dense layer and the class logits. Input ``(..., H, W, 1)`` in [0, 1]."""

    num_classes: int
    features: tuple[int, ...] = DEFAULT_FEATURES
    hidden: int = 64

    @nn.compact
    def __call__(self, x: Array) -> Array:
        x = x - 0.5
        for f in self.features:
            x = nn.relu(nn.Conv(f, (3, 3))(x))
            x = nn.avg_pool(x, (2, 2), strides=(2, 2))
        x = x.reshape(x.shape[:-3] + (-1,))
        x = nn.relu(nn.Dense(self.hidden)(x))
        return nn.Dense(self.num_classes)(x)


@dataclass(frozen=True)
class DetectorWeights:
    """A loaded weights file: the network, its parameters and its temperature."""

    num_classes: int
    features: tuple[int, ...]
    hidden: int
    temperature: float
    params: Any  # flax parameter tree of numpy arrays
    meta: dict

    @property
    def model(self) -> Classifier:
        return Classifier(self.num_classes, self.features, self.hidden)

    def probabilities(self, images: Array) -> Array:
        """Softmax of the tempered logits, ``(..., H, W)`` images -> ``(..., N)``."""
        logits = self.model.apply({"params": self.params}, images[..., None])
        return jax.nn.softmax(logits / self.temperature, axis=-1)


def weights_bytes(params: Any, *, num_classes: int, features: tuple[int, ...], hidden: int,
                  temperature: float, meta: dict | None = None) -> bytes:
    """The weights file's contents (see :func:`load_weights`)."""
    doc = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "image_size": camera.IMAGE_SIZE, "draws_per_image": camera.DRAWS_PER_IMAGE,
        "num_classes": int(num_classes), "features": [int(f) for f in features],
        "hidden": int(hidden), "temperature": float(temperature),
        "meta": dict(meta or {}),
        "params": jax.tree_util.tree_map(np.asarray, serialization.to_state_dict(params)),
    }
    return serialization.msgpack_serialize(doc)


def load_weights(path: str | Path) -> DetectorWeights:
    """Read a detector weights file; a :class:`DetectorWeightsError` names the file
    and what is wrong (missing, not such a file, another camera, parameters that do
    not fit the network)."""
    path = Path(path)
    where = f"detector weights {str(path)!r}"
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise DetectorWeightsError(f"{where}: cannot read ({e.strerror or e})") from None
    try:
        doc = serialization.msgpack_restore(raw)
    except Exception as e:  # msgpack raises several types on garbage
        raise DetectorWeightsError(f"{where}: not a reload detector weights file "
                                   f"(msgpack: {type(e).__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise DetectorWeightsError(f"{where}: not a reload detector weights file "
                                   f"(no format {FORMAT!r} header)")
    if doc.get("format_version") != FORMAT_VERSION:
        raise DetectorWeightsError(f"{where}: format version {doc.get('format_version')!r}, "
                                   f"this reload reads {FORMAT_VERSION}")
    if (doc.get("image_size"), doc.get("draws_per_image")) != (camera.IMAGE_SIZE,
                                                                camera.DRAWS_PER_IMAGE):
        raise DetectorWeightsError(
            f"{where}: trained for {doc.get('image_size')}-pixel images with "
            f"{doc.get('draws_per_image')} draws each; this camera renders "
            f"{camera.IMAGE_SIZE} pixels with {camera.DRAWS_PER_IMAGE}")
    try:
        n = int(doc["num_classes"])
        features = tuple(int(f) for f in doc["features"])
        hidden = int(doc["hidden"])
        temperature = float(doc["temperature"])
        params = doc["params"]
    except (KeyError, TypeError, ValueError) as e:
        raise DetectorWeightsError(f"{where}: header field missing or malformed ({e})") from None
    if not (np.isfinite(temperature) and temperature > 0):
        raise DetectorWeightsError(f"{where}: temperature must be > 0, got {temperature}")
    model = Classifier(n, features, hidden)
    want = jax.eval_shape(lambda: model.init(
        jax.random.PRNGKey(0), jnp.zeros((1, camera.IMAGE_SIZE, camera.IMAGE_SIZE, 1))))
    want = want["params"]
    try:
        got = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float32), params)
        ok = jax.tree_util.tree_structure(got) == jax.tree_util.tree_structure(want) and all(
            a.shape == b.shape for a, b in zip(jax.tree_util.tree_leaves(got),
                                               jax.tree_util.tree_leaves(want), strict=True))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise DetectorWeightsError(f"{where}: parameters do not fit a classifier with "
                                   f"features {features}, hidden {hidden}, {n} classes")
    if not all(np.all(np.isfinite(a)) for a in jax.tree_util.tree_leaves(got)):
        raise DetectorWeightsError(f"{where}: parameters hold NaN or infinite values")
    return DetectorWeights(n, features, hidden, temperature, got, dict(doc.get("meta") or {}))


@functools.lru_cache(maxsize=8)
def _cached(path: str) -> DetectorWeights:
    return load_weights(path)


def bucket_sizes(slots: int) -> tuple[int, ...]:
    """The batch sizes the fast path may render for ``slots`` slots: 0, then
    ``ceil(slots / 2**k)`` for k = 7..0 (duplicates dropped), ascending. A step
    renders the smallest that holds every slot in view."""
    return tuple(sorted({0} | {-(-slots // 2**k) for k in range(8)}))


@functools.lru_cache(maxsize=16)
def slot_classifier(weights_path: str, target_radius: float):
    """``f(u, class_id, distance, alpha, active) -> (S, N)`` probabilities for a flat
    list of S slots (``u``: (S, DRAWS_PER_IMAGE)), rendering and classifying only
    the ``active`` ones; the rows of the others are uniform (1/N).

    Exact for every active slot, however many there are: the active slots are
    gathered into a buffer of the smallest of :func:`bucket_sizes` that holds
    them all (``lax.switch`` on their count), rendered and classified there, and
    scattered back. Under ``vmap`` a ``lax.switch`` on a per-episode count would
    run every branch, so ``f`` is a ``jax.custom_batching.custom_vmap`` whose
    batching rule flattens the batch of episodes into one list of slots and calls
    ``f`` on it: the count, and so the buffer, is then that of the whole batch
    (nested ``vmap`` flattens again)."""
    w = _cached(weights_path)
    n_cls = w.num_classes

    def classify(u, class_id, distance, alpha):
        imgs = jax.vmap(camera.render, in_axes=(0, 0, 0, 0, None))(
            u, class_id, distance, alpha, target_radius)
        return w.probabilities(imgs)

    @custom_vmap
    def f(u, class_id, distance, alpha, active):
        s = active.shape[0]
        sizes = bucket_sizes(s)
        uniform = jnp.full((s, n_cls), 1.0 / n_cls, jnp.float32)

        def branch(k):
            def run(_):
                if k == 0:
                    return uniform
                # indices of the first k active slots; s (out of range) pads the rest
                idx = jnp.nonzero(active, size=k, fill_value=s)[0]
                take = jnp.minimum(idx, s - 1)
                probs = classify(u[take], class_id[take], distance[take], alpha[take])
                return uniform.at[idx].set(probs, mode="drop")
            return run

        count = jnp.sum(active.astype(jnp.int32))
        which = jnp.searchsorted(jnp.asarray(sizes, jnp.int32), count, side="left")
        return jax.lax.switch(which, [branch(k) for k in sizes], None)

    @f.def_vmap
    def _batched(axis_size, in_batched, *args):
        args = [a if b else jnp.broadcast_to(a, (axis_size,) + a.shape)
                for a, b in zip(args, in_batched, strict=True)]
        s = args[0].shape[1]
        flat = [a.reshape((axis_size * s,) + a.shape[2:]) for a in args]
        return f(*flat).reshape(axis_size, s, n_cls), True

    return f


class LearnedDetector(Detector):
    """Probability vectors from a CNN that classifies each slot's camera image
    (:mod:`reload.sim.camera`): ``camera.DRAWS_PER_IMAGE`` uniforms per slot
    (shift, lighting, clutter, pixel noise). ``weights``: a weights file
    (default: the shipped one), read on the first step traced.

    ``fast`` (default): render and classify only the slots in view
    (:func:`slot_classifier`); the rows of slots out of view are uniform.
    ``fast=False`` is the reference path: every slot rendered and classified.
    For a slot in view both give the same probabilities, from the same uniforms,
    up to float32 rounding (XLA's convolutions round differently for other batch
    sizes, in the reference path too: a vmapped episode and the same episode
    alone can differ in the last bits)."""

    name = "learned"

    def __init__(self, weights: str | Path | None = None, name: str | None = None,
                 fast: bool = True) -> None:
        self.weights_path = str(DEFAULT_WEIGHTS if weights is None else Path(weights))
        self.fast = bool(fast)
        if name is not None:
            self.name = name

    def weights(self, params=None) -> DetectorWeights:
        w = _cached(self.weights_path)
        if params is not None and params.num_classes != w.num_classes:
            raise DetectorWeightsError(
                f"detector {self.name!r}: its weights {self.weights_path!r} classify "
                f"{w.num_classes} classes, but SimParams.num_classes={params.num_classes}")
        return w

    def num_draws(self, params):
        return params.max_targets * camera.DRAWS_PER_IMAGE

    def images(self, u: Array, state: core.SimState, geom: core.Geometry, params) -> Array:
        """(T, H, W): every slot's camera image this step."""
        return camera.render_slots(u, state.target_class, geom.distance, geom.alpha,
                                   params.target_radius)

    def detect(self, u, state, geom, params):
        w = self.weights(params)
        if self.fast:
            active = geom.in_fov & core.target_mask(state, params)
            f = slot_classifier(self.weights_path, float(params.target_radius))
            probs = f(u.reshape(params.max_targets, camera.DRAWS_PER_IMAGE),
                      state.target_class, geom.distance, geom.alpha, active)
        else:
            probs = w.probabilities(self.images(u, state, geom, params))
        c = jnp.take_along_axis(probs, state.target_class[:, None], axis=-1)[:, 0]
        return probs, c


def resolve(name: str) -> LearnedDetector:
    """The detector registered as ``name`` = ``"learned:PATH"``: the learned detector
    with the weights file ``PATH`` (``reload detector train --out PATH``), so that
    ``-e detector=learned:PATH`` uses them from the command line. The file is read
    here: a missing or wrong one is a :class:`DetectorWeightsError` naming it."""
    path = name.split(":", 1)[1]
    if not path:
        raise DetectorWeightsError(f"detector {name!r}: give the weights file, "
                                   "learned:PATH (written by `reload detector train`)")
    load_weights(path)
    return LearnedDetector(path, name=name)
