"""An off-the-shelf detector: ultralytics YOLO on the camera's rendered frame.

``YoloDetector("best.pt")`` is a :class:`~reload.sim.detectors.Detector` that,
at every step, renders each target slot's camera image in JAX
(:func:`reload.sim.camera.render_slots`, the learned detector's camera and
uniforms), hands the frames to an ultralytics YOLO *detection* model through
``jax.pure_callback`` (torch runs on the host, outside XLA) and turns its boxes
into the slot's probability vector:

- ``s_c``: the highest confidence of a box of class ``c`` (0 when none);
- ``m = max_c s_c``; the probabilities are ``m * s / sum(s) + (1 - m) / N``:
  a frame with no box is uniform, a single sure box is nearly one-hot.

The model's class list must have ``SimParams.num_classes`` names, in the
simulator's class order. The weights file is the user's (``model.train`` writes
``best.pt``); nothing is downloaded: the model is loaded from that path only,
and ultralytics' network features are turned off first (:func:`offline`).

Install it with ``pip install reload[yolo]`` (ultralytics and torch). Register a
weights file, or name it with the ``yolo:`` prefix::

    from reload.sim.detectors import register_detector
    from reload.sim.yolo import YoloDetector
    register_detector(YoloDetector("runs/detect/train/weights/best.pt"))
    params = SimParams(detector="yolo")
    params = SimParams(detector="yolo:runs/detect/train/weights/best.pt")  # the same

It runs inside the jitted step (``jit``, ``vmap``: the callback gets the whole
batch of frames at once), but at the speed of torch on the host: it is for
evaluation and experiments, not for training a policy.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import boxnet, camera
from reload.sim.detectors import Detector
from reload.sim.frames_detector import DEFAULT_MAX_BOXES, FramesDetector

Array = jax.Array

#: the size the 32-pixel camera frame is scaled to for YOLO (a multiple of its stride 32)
DEFAULT_IMGSZ = 64


def offline() -> None:
    """Turn off what ultralytics fetches or sends on its own: its update check,
    analytics (``sync``) and hub calls. Call before importing ultralytics."""
    os.environ.setdefault("YOLO_OFFLINE", "true")  # is_online() compares with "true"
    os.environ.setdefault("YOLO_VERBOSE", "False")


def frames_to_rgb(images: np.ndarray, imgsz: int = DEFAULT_IMGSZ) -> list[np.ndarray]:
    """``(B, H, W)`` grey frames in [0, 1] -> ``B`` uint8 ``(imgsz, imgsz, 3)``
    images (nearest-neighbour upscaling, the grey level on every channel)."""
    images = np.asarray(images, np.float32)
    rep = imgsz // images.shape[-1]
    if rep * images.shape[-1] != imgsz:
        raise ValueError(f"imgsz {imgsz} must be a multiple of the frame size "
                         f"{images.shape[-1]}")
    big = np.repeat(np.repeat(images, rep, axis=-2), rep, axis=-1)
    u8 = np.clip(np.rint(big * 255.0), 0, 255).astype(np.uint8)
    return [np.repeat(f[..., None], 3, axis=-1) for f in u8]


def boxes_to_probabilities(classes: np.ndarray, confidences: np.ndarray,
                           num_classes: int) -> np.ndarray:
    """One frame's boxes (class ids, confidences) -> its ``(N,)`` probability vector
    (see the module's docstring)."""
    s = np.zeros(num_classes, np.float64)
    for c, p in zip(np.asarray(classes, int), np.asarray(confidences, float), strict=True):
        if 0 <= c < num_classes:
            s[c] = max(s[c], p)
    m = float(s.max())
    if m <= 0.0:
        return np.full(num_classes, 1.0 / num_classes, np.float32)
    probs = m * s / s.sum() + (1.0 - m) / num_classes
    return probs.astype(np.float32)


@functools.lru_cache(maxsize=4)
def load_model(path: str):
    """The ultralytics model in the weights file ``path`` (a ``.pt`` it wrote).
    Without ultralytics, or for a missing or unreadable file, a ``ValueError`` or
    ``FileNotFoundError`` whose message says which."""
    offline()
    try:
        from ultralytics import YOLO
    except ImportError:
        raise ValueError("the yolo detectors need ultralytics: pip install "
                         "'reload[yolo]'") from None
    if not Path(path).is_file():
        raise FileNotFoundError(f"YOLO weights {path!r}: no such file (the yolo detector "
                                "downloads nothing; give a weights file you trained)")
    try:
        return YOLO(path, task="detect")
    except Exception as e:  # torch's unpickling errors differ by what is wrong
        raise ValueError(f"YOLO weights {path!r}: not an ultralytics weights file "
                         f"({type(e).__name__}: {str(e)[:120]})") from None


class YoloDetector(Detector):
    """Probability vectors from an ultralytics YOLO detection model run on each
    slot's camera frame (module docstring). ``weights``: the model's ``.pt`` file;
    ``imgsz``: the frame's size for YOLO; ``conf``: its confidence threshold."""

    name = "yolo"

    def __init__(self, weights: str | Path, name: str | None = None,
                 imgsz: int = DEFAULT_IMGSZ, conf: float = 0.01) -> None:
        self.weights_path = str(weights)
        self.imgsz = int(imgsz)
        self.conf = float(conf)
        if name is not None:
            self.name = name

    def num_draws(self, params):
        return params.max_targets * camera.DRAWS_PER_IMAGE

    def probabilities(self, images: np.ndarray, num_classes: int) -> np.ndarray:
        """``(..., H, W)`` frames -> ``(..., N)`` probabilities (on the host)."""
        images = np.asarray(images)
        lead = images.shape[:-2]
        flat = images.reshape((-1,) + images.shape[-2:])
        out = np.full((flat.shape[0], num_classes), 1.0 / num_classes, np.float32)
        if flat.shape[0]:
            model = load_model(self.weights_path)
            if len(model.names) != num_classes:
                raise ValueError(f"YOLO weights {self.weights_path!r} detect "
                                 f"{len(model.names)} classes, but SimParams.num_classes="
                                 f"{num_classes}")
            results = model.predict(frames_to_rgb(flat, self.imgsz), imgsz=self.imgsz,
                                    conf=self.conf, device="cpu", verbose=False)
            for i, r in enumerate(results):
                out[i] = boxes_to_probabilities(r.boxes.cls.cpu().numpy(),
                                                r.boxes.conf.cpu().numpy(), num_classes)
        return out.reshape(lead + (num_classes,))

    def detect(self, u, state, geom, params):
        n = params.num_classes
        imgs = camera.render_slots(u, state.target_class, geom.distance, geom.alpha,
                                   params.target_radius)
        shape = jax.ShapeDtypeStruct(imgs.shape[:-2] + (n,), jnp.float32)
        probs = jax.pure_callback(lambda x: self.probabilities(x, n), shape, imgs,
                                  vmap_method="expand_dims")
        c = jnp.take_along_axis(probs, state.target_class[:, None], axis=-1)[:, 0]
        return probs, c


def write_dataset(out_dir: str | Path, n: int, seed: int = 0, *,
                  class_names: tuple[str, ...] | None = None, imgsz: int = DEFAULT_IMGSZ,
                  target_radius: float = 25.0, val_share: float = 0.25) -> Path:
    """Render ``n`` camera frames, drawn as ``reload detector train`` draws its data
    (:func:`reload.sim.camera.sample_renders`), into an ultralytics
    dataset under ``out_dir``: ``images/{train,val}/*.png``, YOLO box labels
    ``labels/{train,val}/*.txt`` (the icon's box: its centre shifted as the camera
    shifts it, its half-height ``camera.half_size``, its half-width that times the
    turn's squeeze) and ``data.yaml``; returns the path of ``data.yaml``."""
    from PIL import Image

    from reload.sim.params import SimParams

    names = tuple(class_names or SimParams().class_names)
    out = Path(out_dir)
    draw = jax.jit(camera.sample_renders, static_argnums=(1, 2, 3, 4))
    imgs, cls, dist, alpha, u = (np.asarray(x) for x in draw(
        jax.random.PRNGKey(seed), n, len(names), SimParams().diagonal, target_radius))
    size = camera.IMAGE_SIZE
    half_h = np.asarray(camera.half_size(jnp.asarray(dist), target_radius))
    rad = np.deg2rad(alpha)
    half_w = half_h * np.sqrt(np.cos(rad) ** 2 + (camera.DEPTH_RATIO * np.sin(rad)) ** 2)
    shift = (u[:, 0:2] - 0.5) * 2.0 * camera.MAX_SHIFT
    n_val = max(1, int(round(n * val_share)))
    for i, frame in enumerate(frames_to_rgb(imgs, imgsz)):
        split = "val" if i < n_val else "train"
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        Image.fromarray(frame).save(out / "images" / split / f"{i:05d}.png")
        cx, cy = 0.5 * size + shift[i, 0], 0.5 * size + shift[i, 1]
        x0, x1 = np.clip([cx - half_w[i], cx + half_w[i]], 0, size)
        y0, y1 = np.clip([cy - half_h[i], cy + half_h[i]], 0, size)
        box = ((x0 + x1) / 2 / size, (y0 + y1) / 2 / size, (x1 - x0) / size, (y1 - y0) / size)
        (out / "labels" / split / f"{i:05d}.txt").write_text(
            f"{cls[i]} " + " ".join(f"{v:.6f}" for v in box) + "\n")
    lines = [f"path: {out.resolve()}", "train: images/train", "val: images/val", "names:"]
    lines += [f"  {i}: {name}" for i, name in enumerate(names)]
    data = out / "data.yaml"
    data.write_text("\n".join(lines) + "\n")
    return data


def frame_boxes(results: list, num_classes: int, k: int) -> tuple[np.ndarray, ...]:
    """ultralytics results of B frames -> ``(boxes (B, K, 4), scores (B, K, N),
    valid (B, K))``: each frame's K most confident boxes, a box's scores its
    confidence on its class (0 elsewhere), padded with invalid rows."""
    b = len(results)
    boxes = np.zeros((b, k, 4), np.float32)
    scores = np.zeros((b, k, num_classes), np.float32)
    valid = np.zeros((b, k), bool)
    for i, r in enumerate(results):
        xyxy, cls = r.boxes.xyxy.cpu().numpy(), r.boxes.cls.cpu().numpy().astype(int)
        conf = r.boxes.conf.cpu().numpy()
        for j, d in enumerate(np.argsort(-conf)[:k]):
            if 0 <= cls[d] < num_classes:
                boxes[i, j], scores[i, j, cls[d]], valid[i, j] = xyxy[d], conf[d], True
    return boxes, scores, valid


class YoloFramesDetector(FramesDetector):
    """An ultralytics YOLO model on the whole camera frame (``detector="frames"``'s
    frame, association and missed-detection rule; only the boxes come from YOLO,
    through ``jax.pure_callback``). Train it on
    :func:`reload.train.frames_yolo.write_yolo_dataset`'s frames, at the frame's
    size. ``conf``: YOLO's confidence threshold (a box counts above it)."""

    name = "yolo-frames"

    def __init__(self, weights: str | Path, name: str | None = None,
                 max_boxes: int = DEFAULT_MAX_BOXES, conf: float = 0.25) -> None:
        super().__init__(None, name=name, max_boxes=max_boxes, threshold=conf)
        self.weights_path = str(weights)

    def weights(self, params=None):  # the YOLO file is checked when first run
        return None

    def class_probs(self, dets, params):
        """None: YOLO's box confidences are not a softmax's logits (the association's
        default rule turns them into probability vectors)."""
        return None

    def _host_boxes(self, rgb: np.ndarray, num_classes: int):
        rgb = np.asarray(rgb)
        lead = rgb.shape[:-3]
        flat = rgb.reshape((-1,) + rgb.shape[-3:])
        model = load_model(self.weights_path)
        if len(model.names) != num_classes:
            raise ValueError(f"YOLO weights {self.weights_path!r} detect {len(model.names)} "
                             f"classes, but SimParams.num_classes={num_classes}")
        # ultralytics takes a NumPy image as OpenCV's BGR (it trained on PNG files it
        # read with OpenCV): the channels reversed, or the colours of the classes swap
        imgs = [np.ascontiguousarray(np.clip(np.rint(f[..., ::-1] * 255.0), 0, 255)
                                     .astype(np.uint8)) for f in flat]
        res = model.predict(imgs, imgsz=flat.shape[-2], conf=self.threshold, device="cpu",
                            verbose=False) if len(imgs) else []
        out = frame_boxes(res, num_classes, self.max_boxes)
        return tuple(a.reshape(lead + a.shape[1:]) for a in out)

    def boxes(self, rgb, params):
        n, k = params.num_classes, self.max_boxes
        shapes = (jax.ShapeDtypeStruct((k, 4), jnp.float32),
                  jax.ShapeDtypeStruct((k, n), jnp.float32),
                  jax.ShapeDtypeStruct((k,), jnp.bool_))
        b, s, v = jax.pure_callback(lambda x: self._host_boxes(x, n), shapes, rgb,
                                    vmap_method="expand_dims")
        return boxnet.Detections(b, s, jnp.max(s, axis=-1), v)


def resolve(name: str) -> YoloDetector:
    """The detector registered as ``name`` = ``"yolo:PATH"`` (the registry calls this
    the first time such a name is looked up); loads the weights now, so a bad file
    is refused at once rather than inside the jitted step."""
    det = YoloDetector(name.split(":", 1)[1], name=name)
    load_model(det.weights_path)
    return det


def resolve_frames(name: str) -> YoloFramesDetector:
    """The detector registered as ``name`` = ``"yolo-frames:PATH"``: a YOLO model on
    the whole camera frame (:class:`YoloFramesDetector`); loads the weights now."""
    det = YoloFramesDetector(name.split(":", 1)[1], name=name)
    load_model(det.weights_path)
    return det
