"""``detector="frames"``: the box detector looks at the robot's camera frame.

At every step :class:`FramesDetector` renders the robot's first-person RGB frame
(:func:`reload.sim.frames.render_frame`, the whole scene: floor, backdrop,
walls, every target, occlusion, clutter and noise), runs the project's own
CenterNet (:mod:`reload.sim.boxnet`) on it, decodes K boxes with class scores,
and matches them to the targets (:mod:`reload.sim.association`): a box goes to
the target whose anchor it covers (``Frame.anchor``: the projected centre, or
the middle of the part in the frame for a target that overflows the frame; the
nearest in depth if it covers several), the matched target's probability
vector is the box's calibrated class probabilities
(:meth:`FramesDetector.class_probs`), a box that covers no target is dropped,
and a target in view with no box is uniform or not observed
(``SimParams.missed_detection``). The core counts a slot where
``geometry.in_fov & observed`` (``Detector.detect_observed``).

The step's randomness for the frame (clutter, lighting, pixel noise) comes from
its :data:`KEY_DRAWS` uniforms, turned back into the 64 random bits of a
threefry key (:func:`key_from_uniforms`), so the same step key gives the same
frame, as the formula's noise does.

The weights are the shipped ``reload/pretrained/frames-detector.msgpack``
(trained by ``reload detector train --model frames``; its provenance is the
``.json`` beside it), or any file named with the ``frames:`` prefix::

    SimParams(detector="frames:runs/detector/frames-detector.msgpack")

whose weights are read when the name is first used (so a missing or corrupt
file is refused when the ``SimParams`` is made).
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp

from reload.sim import association, boxnet, core, frames
from reload.sim.detectors import Detector
from reload.sim.learned import DetectorWeightsError

Array = jax.Array

#: uniforms a step draws for its frame: 4 x 23 random bits, 64 of them make the key
KEY_DRAWS = 4
#: boxes decoded per frame (K)
DEFAULT_MAX_BOXES = 8
#: a box counts when its top class score reaches this
DEFAULT_THRESHOLD = 0.3


def key_from_uniforms(u: Array) -> Array:
    """A raw ``uint32[2]`` PRNG key from :data:`KEY_DRAWS` uniforms of
    :func:`reload.sim.core.bits_to_uniform` (each carries 23 exact random bits:
    ``u * 2**23 - 0.5`` is an integer in float32): 23 bits of the first two and
    9 of the last two make each 32-bit word."""
    b = (u[:KEY_DRAWS] * float(1 << 23) - 0.5).astype(jnp.uint32)
    return jnp.stack([b[0] | (b[2] << 23), b[1] | (b[3] << 23)]).astype(jnp.uint32)


class FramesDetector(Detector):
    """The box detector on the camera's frame (module docstring). ``weights``: a
    box-detector weights file (default: the shipped one); ``max_boxes``: K;
    ``threshold``: the top score a box needs to count."""

    name = "frames"

    def __init__(self, weights: str | Path | None = None, name: str | None = None,
                 max_boxes: int = DEFAULT_MAX_BOXES,
                 threshold: float = DEFAULT_THRESHOLD) -> None:
        self.weights_path = str(boxnet.DEFAULT_WEIGHTS if weights is None else Path(weights))
        self.max_boxes = int(max_boxes)
        self.threshold = float(threshold)
        if name is not None:
            self.name = name

    def weights(self, params=None) -> boxnet.BoxNetWeights:
        """The loaded weights, checked against ``params`` (classes, frame size)."""
        w = boxnet.cached_weights(self.weights_path)
        if params is not None:
            if params.num_classes != w.num_classes:
                raise DetectorWeightsError(
                    f"detector {self.name!r}: its weights {self.weights_path!r} detect "
                    f"{w.num_classes} classes, but SimParams.num_classes={params.num_classes}")
            size = int(params.frame_size)
            if size != w.frame_size:
                raise DetectorWeightsError(
                    f"detector {self.name!r}: its weights {self.weights_path!r} were trained "
                    f"on {w.frame_size}-pixel frames, but SimParams.frame_size={size}")
        return w

    def num_draws(self, params):
        return KEY_DRAWS

    def frame(self, u: Array, state: core.SimState, params) -> frames.Frame:
        """This step's camera frame (and its true boxes), from the step's uniforms."""
        return frames.render_frame(key_from_uniforms(u), state, params)

    def boxes(self, rgb: Array, params) -> boxnet.Detections:
        """The K decoded boxes of one ``(S, S, 3)`` frame."""
        heat, reg = self.weights(params).apply(rgb)
        return boxnet.decode(heat, reg, self.max_boxes, self.threshold)

    def class_probs(self, dets: boxnet.Detections, params) -> Array | None:
        """(K, N) each box's class probabilities: the softmax of its class logits at
        its cell over the weights' fitted temperature (``meta["temperature"]``,
        fitted by training on held-out frames: a CenterNet's heatmap peaks are
        trained towards Gaussian targets, so their sigmoids, about 0.4-0.5 at a
        true box here, are not class probabilities); None for weights without a
        temperature (association's default rule)."""
        t = self.weights(params).meta.get("temperature")
        if t is None:
            return None
        return jax.nn.softmax(boxnet.logits_of(dets.scores) / float(t), axis=-1)

    def associate(self, u: Array, state: core.SimState, geom: core.Geometry, params
                  ) -> tuple[frames.Frame, boxnet.Detections, association.Association]:
        """The frame, its boxes and their association to the target slots (what
        a viewer draws; :meth:`detect_observed` keeps only the association)."""
        fr = self.frame(u, state, params)
        dets = self.boxes(fr.rgb, params)
        candidates = geom.in_fov & core.target_mask(state, params)
        assoc = association.associate(dets.boxes, dets.scores, dets.valid, fr.anchor,
                                      geom.distance, candidates, params.missed_detection,
                                      self.class_probs(dets, params))
        return fr, dets, assoc

    def detect_observed(self, u, state, geom, params):
        _, _, a = self.associate(u, state, geom, params)
        c = jnp.take_along_axis(a.probs, state.target_class[:, None], axis=-1)[:, 0]
        return a.probs, c, a.observed

    def detect(self, u, state, geom, params):
        probs, c, _ = self.detect_observed(u, state, geom, params)
        return probs, c


def resolve(name: str) -> FramesDetector:
    """The detector registered as ``name`` = ``"frames:PATH"`` (the registry calls
    this on first use); reads the weights now, so a bad file is refused at once."""
    path = name.split(":", 1)[1]
    det = FramesDetector(path, name=name)
    det.weights()
    return det
