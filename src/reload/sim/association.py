"""Boxes to targets: how a frame's detections become the step's probability vectors.

A box detector reports, for one camera frame, K boxes ``x0, y0, x1, y1`` (pixels)
with a score per class in [0, 1] and a flag saying whether the box counts (its
top score reached the detector's threshold). The simulator knows where every
target is, so it knows where each target's centre projects in the frame and
how far its extent reaches: ``Frame.anchor`` is the projected centre while the
target's whole extent is in the frame, and the middle of the part in the frame
(its box clipped to the frame) for a close target that overflows the frame or
surrounds the camera (:mod:`reload.sim.frames`). :func:`associate` matches boxes
to targets with these rules (docs/detector.md, "From boxes to probability vectors"):

1. **A box covers a target** when the target is a candidate (in use and in the
   field of view: ``geometry.in_fov & target_mask``) and its anchor lies inside
   the box (edges included). (So a box of a target that fills the frame, or of
   the part of it that shows at the frame's edge, covers it; with the projected
   centre alone, a close target whose centre projects at the frame's edge would
   need a box reaching exactly that edge.)
2. **A box covering several targets** goes to the one nearest in depth (the
   smallest distance from the robot): the nearer target is in front, so it is
   the one the box most likely shows. Equal depths go to the lower slot.
3. **A target matched by several boxes** takes the box with the highest top
   score.
4. **A matched target's probability vector** is its box's class probabilities:
   by default its class scores ``s`` normalised with the rule of the YOLO adapter
   (:mod:`reload.sim.yolo`), ``m s / sum(s) + (1 - m) / N`` with ``m = max s`` (a
   sure box, m near 1, is nearly its normalised scores; a weak one is mostly
   uniform); or the detector's own calibrated vector (``class_probs``: the frames
   detector's weights carry a temperature, and its vector is the softmax of the
   box's class logits over it, :mod:`reload.sim.frames_detector`).
5. **A box matched to no target** (it covers no candidate's centre) is a false
   detection, and is dropped: it says nothing about any target the robot is
   scoring. It costs nothing in the reward.
6. **A candidate with no box** (a missed detection) follows
   ``SimParams.missed_detection``:

   - ``"uniform"`` (the default): the slot is observed with the uniform vector
     (1/N each; entropy 1). A miss costs what an uninformative look costs.
   - ``"unobserved"``: the slot is not observed this step (the core does not
     count the step for it: no entropy, no observation, not "in view").

Everything is pure ``jax.numpy`` on fixed shapes: it runs under ``jit`` and
``vmap``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.sim.params import MISSED_DETECTION_RULES

Array = jax.Array

#: the values of ``SimParams.missed_detection``
MISSED_RULES = MISSED_DETECTION_RULES


class Association(NamedTuple):
    """What :func:`associate` decided for one frame (T targets, K boxes, N classes)."""

    probs: Array     # (T, N) probability vector of every slot (uniform where unmatched)
    observed: Array  # (T,) bool: the slot counts as observed this step if in view
    matched: Array   # (T,) bool: a box was matched to the slot
    box_target: Array  # (K,) int32: the slot each box went to, -1 for none (false detection)


def box_probabilities(scores: Array) -> Array:
    """``(..., N)`` class scores in [0, 1] -> probability vectors:
    ``m s / sum(s) + (1 - m) / N`` with ``m = max s`` (uniform when all are 0)."""
    n = scores.shape[-1]
    s = jnp.clip(scores, 0.0, 1.0)
    m = jnp.max(s, axis=-1, keepdims=True)
    total = jnp.sum(s, axis=-1, keepdims=True)
    share = jnp.where(total > 0, s / jnp.maximum(total, 1e-12), 1.0 / n)
    return m * share + (1.0 - m) / n


def covers(boxes: Array, valid: Array, centers: Array, candidates: Array) -> Array:
    """``(K, T)`` bool: box k counts and contains candidate t's projected centre."""
    x, y = centers[None, :, 0], centers[None, :, 1]
    inside = ((boxes[:, None, 0] <= x) & (x <= boxes[:, None, 2])
              & (boxes[:, None, 1] <= y) & (y <= boxes[:, None, 3]))
    return inside & valid[:, None] & candidates[None, :]


def associate(boxes: Array, scores: Array, valid: Array, centers: Array, depth: Array,
              candidates: Array, missed: str = "uniform",
              class_probs: Array | None = None) -> Association:
    """Match one frame's boxes to its targets (module docstring, rules 1-6).

    ``boxes`` (K, 4) pixels ``x0, y0, x1, y1``; ``scores`` (K, N) class scores in
    [0, 1]; ``valid`` (K,) bool; ``centers`` (T, 2) the targets' anchors ``x, y``
    in pixels (``Frame.anchor``); ``depth`` (T,) distances from the robot; ``candidates`` (T,) bool,
    the slots in use and in view; ``missed``: one of :data:`MISSED_RULES`;
    ``class_probs`` (K, N): each box's probability vector, if the detector has its
    own (the frames detector's calibrated softmax); default rule 4's
    :func:`box_probabilities` of ``scores``."""
    if missed not in MISSED_RULES:
        raise ValueError(f"missed detection rule {missed!r}: must be one of {MISSED_RULES}")
    k, n = scores.shape
    t = centers.shape[0]
    cov = covers(boxes, valid, centers, candidates)  # (K, T)
    # rule 2: each box to the covered target nearest in depth (argmin takes the lower slot)
    d = jnp.where(cov, depth[None, :], jnp.inf)
    nearest = jnp.argmin(d, axis=1)
    hit = jnp.any(cov, axis=1)
    box_target = jnp.where(hit, nearest, -1).astype(jnp.int32)
    assign = box_target[:, None] == jnp.arange(t)[None, :]  # (K, T)
    # rule 3: each target keeps its most confident box
    conf = jnp.max(scores, axis=-1)
    best = jnp.argmax(jnp.where(assign, conf[:, None], -jnp.inf), axis=0)  # (T,)
    matched = jnp.any(assign, axis=0)
    per_box = box_probabilities(scores) if class_probs is None else class_probs
    probs = jnp.where(matched[:, None], per_box[best],
                      jnp.full((t, n), 1.0 / n, scores.dtype))
    if missed == "uniform":
        observed = jnp.ones((t,), bool)
    else:  # a candidate with no box is not observed; other slots are masked anyway
        observed = matched | ~candidates
    return Association(probs, observed, matched, box_target)
