"""The project's own box detector: a small CenterNet on the camera's RGB frame.

:class:`BoxNet` maps an ``(S, S, 3)`` frame (``S = SimParams.frame_size``) to a
per-class heatmap and a box regression on a grid of stride :data:`STRIDE`, as
CenterNet does (Zhou et al., "Objects as Points", 2019): an object is the peak
of its class's heatmap at its box's centre, with the centre's offset inside the
cell and the box's log width and height regressed at that cell.
:func:`decode` turns the outputs into a fixed number K of boxes: the peaks of
the class-wise maximum of the heatmaps, kept where they equal their 3 x 3 max
pool (CenterNet's "NMS"), the K highest, each with the N class scores at its
cell. Everything is fixed-shape ``jax.numpy``: the network and the decoder run
inside the jitted, vmapped step.

The network is a tiny encoder-decoder, sized for the loop's speed target (one
frame per env-step): a dense layer on 4 x 4 patches (to 1/4) and a 3 x 3
convolution, stride-2 3 x 3 convolutions to 1/8 and 1/16 with one more 3 x 3
at 1/16 for context, added back at 1/8 and upsampled to 1/4, fused with the
1/4 features by a dense layer, then the dense heads. Its receptive field
(about 100 pixels) covers the whole 64-pixel frame, which a target closer than
about 100 units fills.

The weights file (msgpack, ``flax.serialization``) holds a header (format,
version, frame size, stride, classes, widths), the parameters as msgpack bytes
and their sha256, so a corrupted file is refused even without its provenance
JSON. :func:`load_weights` names the file and what is wrong in a
:class:`~reload.sim.learned.DetectorWeightsError`.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from reload.sim.learned import DetectorWeightsError

Array = jax.Array

FORMAT = "reload-box-detector"
FORMAT_VERSION = 1
STRIDE = 4
#: widths of the 1/4 stem, the 1/8 and 1/16 stages and the fused 1/4 features
DEFAULT_FEATURES = (16, 24, 16)
#: the initial heatmap bias: sigmoid(-2.19) = 0.1, CenterNet's prior
HEAT_PRIOR = -2.19
#: the shipped weights
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "pretrained" / "frames-detector.msgpack"


class BoxNet(nn.Module):
    """``(..., S, S, 3)`` frames in [0, 1] -> ``(heat logits (..., S/4, S/4, N),
    regression (..., S/4, S/4, 4))``; the regression is the centre's offset in
    its cell (two logits of a sigmoid) and the box's log width and height in
    units of the stride. ``features``: widths of the 1/4 stem, the 1/8 and 1/16
    stages and the fused 1/4 features."""

    num_classes: int
    features: tuple[int, ...] = DEFAULT_FEATURES

    @nn.compact
    def __call__(self, x: Array) -> tuple[Array, Array]:
        stem, f8, fused = self.features
        x4 = nn.relu(nn.Dense(stem)(space_to_depth(x - 0.5, STRIDE)))
        x4 = nn.relu(nn.Conv(stem, (3, 3))(x4))
        x8 = nn.relu(nn.Conv(f8, (3, 3), strides=2)(x4))
        x16 = nn.relu(nn.Conv(f8, (3, 3), strides=2)(x8))
        x16 = nn.relu(nn.Conv(f8, (3, 3))(x16))
        x8 = nn.relu(nn.Conv(f8, (3, 3))(x8) + upsample(x16))
        up = upsample(x8)
        y = nn.relu(nn.Dense(fused)(jnp.concatenate([x4, up], axis=-1)))
        heat = nn.Dense(self.num_classes,
                        bias_init=nn.initializers.constant(HEAT_PRIOR))(y)
        reg = nn.Dense(4)(y)
        return heat, reg


def upsample(x: Array) -> Array:
    """``(..., H, W, C)`` -> ``(..., 2H, 2W, C)``, nearest neighbour."""
    return jnp.repeat(jnp.repeat(x, 2, axis=-3), 2, axis=-2)


def space_to_depth(x: Array, b: int) -> Array:
    """``(..., H, W, C)`` -> ``(..., H/b, W/b, b*b*C)``: each b x b patch as one vector.
    The stem is a dense layer on these patches (a b x b convolution of stride b):
    XLA's CPU convolution of a 3-channel input is several times slower than this
    matmul (measured, docs/detector.md)."""
    *lead, h, w, c = x.shape
    x = x.reshape((*lead, h // b, b, w // b, b, c))
    x = jnp.swapaxes(x, -4, -3)
    return x.reshape((*lead, h // b, w // b, b * b * c))


class Detections(NamedTuple):
    """K decoded boxes of one frame."""

    boxes: Array   # (K, 4) x0, y0, x1, y1 in pixels
    scores: Array  # (K, N) class scores in [0, 1] at the box's cell
    score: Array   # (K,) the top class score
    valid: Array   # (K,) bool: score >= the threshold


def decode(heat: Array, reg: Array, k: int, threshold: float) -> Detections:
    """One frame's outputs (``(G, G, N)``, ``(G, G, 4)``) -> its K best boxes
    (module docstring). A peak is a cell whose class-wise maximum equals the
    3 x 3 max pool around it."""
    g_h, g_w, n = heat.shape
    s = jax.nn.sigmoid(heat)
    top = jnp.max(s, axis=-1)
    # a flat top (equal neighbours) would pass as several peaks: ties go to the
    # first cell in raster order, by a bias (under 1e-4) that only breaks ties
    order = jnp.arange(g_h * g_w, dtype=jnp.float32).reshape(g_h, g_w)
    tb = top - 1e-4 * order / (g_h * g_w)
    pooled = jax.lax.reduce_window(tb, -jnp.inf, jax.lax.max, (3, 3), (1, 1), "SAME")
    peak = jnp.where(tb >= pooled, top, 0.0).reshape(-1)
    score, idx = jax.lax.top_k(peak, k)
    iy, ix = idx // g_w, idx % g_w
    r = reg.reshape(-1, 4)[idx]
    cx = (ix.astype(jnp.float32) + jax.nn.sigmoid(r[:, 0])) * STRIDE
    cy = (iy.astype(jnp.float32) + jax.nn.sigmoid(r[:, 1])) * STRIDE
    w = jnp.exp(jnp.clip(r[:, 2], -4.0, 4.0)) * STRIDE
    h = jnp.exp(jnp.clip(r[:, 3], -4.0, 4.0)) * STRIDE
    boxes = jnp.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=-1)
    scores = s.reshape(-1, n)[idx]
    return Detections(boxes, scores, score, score >= threshold)


def logits_of(scores: Array) -> Array:
    """The logits whose sigmoids are ``scores`` (clipped away from 0 and 1)."""
    s = jnp.clip(scores, 1e-6, 1.0 - 1e-6)
    return jnp.log(s) - jnp.log1p(-s)


@dataclass(frozen=True)
class BoxNetWeights:
    """A loaded weights file."""

    num_classes: int
    frame_size: int
    features: tuple[int, ...]
    params: Any  # flax parameter tree of numpy arrays
    meta: dict

    @property
    def model(self) -> BoxNet:
        return BoxNet(self.num_classes, self.features)

    def apply(self, frames: Array) -> tuple[Array, Array]:
        """``(..., S, S, 3)`` -> the network's heat logits and regression."""
        return self.model.apply({"params": self.params}, frames)


def init_params(key: Array, num_classes: int, frame_size: int,
                features: tuple[int, ...] = DEFAULT_FEATURES) -> Any:
    """Fresh parameters of a :class:`BoxNet` for ``frame_size``-pixel frames."""
    x = jnp.zeros((1, frame_size, frame_size, 3), jnp.float32)
    return BoxNet(num_classes, tuple(features)).init(key, x)["params"]


def weights_bytes(params: Any, *, num_classes: int, frame_size: int,
                  features: tuple[int, ...], meta: dict | None = None) -> bytes:
    """The weights file's contents (see :func:`load_weights`)."""
    payload = serialization.msgpack_serialize(
        jax.tree_util.tree_map(np.asarray, serialization.to_state_dict(params)))
    doc = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "stride": STRIDE,
        "frame_size": int(frame_size), "num_classes": int(num_classes),
        "features": [int(f) for f in features], "meta": dict(meta or {}),
        "params_sha256": hashlib.sha256(payload).hexdigest(), "params": payload,
    }
    return serialization.msgpack_serialize(doc)


def _header(doc: Any, where: str) -> tuple[int, int, tuple[int, ...], bytes]:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise DetectorWeightsError(f"{where}: not a reload box-detector weights file "
                                   f"(no format {FORMAT!r} header)")
    if doc.get("format_version") != FORMAT_VERSION or doc.get("stride") != STRIDE:
        raise DetectorWeightsError(
            f"{where}: format version {doc.get('format_version')!r}, stride "
            f"{doc.get('stride')!r}; this reload reads version {FORMAT_VERSION}, stride {STRIDE}")
    try:
        n, size = int(doc["num_classes"]), int(doc["frame_size"])
        features = tuple(int(f) for f in doc["features"])
        payload, digest = doc["params"], str(doc["params_sha256"])
    except (KeyError, TypeError, ValueError) as e:
        raise DetectorWeightsError(f"{where}: header field missing or malformed ({e})") from None
    if not isinstance(payload, bytes) or hashlib.sha256(payload).hexdigest() != digest:
        raise DetectorWeightsError(f"{where}: corrupt (the parameters' sha256 does not match "
                                   "the header's)")
    if len(features) != len(DEFAULT_FEATURES) or min(features) < 1:
        raise DetectorWeightsError(f"{where}: features {features} do not describe a BoxNet "
                                   f"({len(DEFAULT_FEATURES)} widths >= 1)")
    return n, size, features, payload


def load_weights(path: str | Path) -> BoxNetWeights:
    """Read a box-detector weights file; a :class:`DetectorWeightsError` names the file
    and what is wrong (missing, not such a file, corrupt, parameters that do not fit)."""
    path = Path(path)
    where = f"box-detector weights {str(path)!r}"
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise DetectorWeightsError(f"{where}: cannot read ({e.strerror or e})") from None
    try:
        doc = serialization.msgpack_restore(raw)
    except Exception as e:  # msgpack raises several types on garbage
        raise DetectorWeightsError(f"{where}: not a reload box-detector weights file "
                                   f"(msgpack: {type(e).__name__})") from None
    n, size, features, payload = _header(doc, where)
    if n < 2 or size < 8 or size % 8:
        raise DetectorWeightsError(f"{where}: {n} classes at frame size {size}: needs >= 2 "
                                   "classes and a frame size that is a multiple of 8")
    want = jax.eval_shape(lambda: init_params(jax.random.PRNGKey(0), n, size, features))
    try:
        got = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float32),
                                     serialization.msgpack_restore(payload))
        ok = jax.tree_util.tree_structure(got) == jax.tree_util.tree_structure(want) and all(
            a.shape == b.shape for a, b in zip(jax.tree_util.tree_leaves(got),
                                               jax.tree_util.tree_leaves(want), strict=True))
    except Exception:  # a payload that is not a parameter tree
        ok = False
    if not ok:
        raise DetectorWeightsError(f"{where}: parameters do not fit a BoxNet with features "
                                   f"{features} and {n} classes")
    if not all(np.all(np.isfinite(a)) for a in jax.tree_util.tree_leaves(got)):
        raise DetectorWeightsError(f"{where}: parameters hold NaN or infinite values")
    return BoxNetWeights(n, size, features, got, dict(doc.get("meta") or {}))


@functools.lru_cache(maxsize=8)
def cached_weights(path: str) -> BoxNetWeights:
    """:func:`load_weights`, read once per path and process."""
    return load_weights(path)
