"""The box detector's frames in YOLO format, for training an off-the-shelf detector.

:func:`write_yolo_dataset` draws frames as ``reload detector train --model
frames`` does (:func:`reload.train.frames_detector.sample_frame`: random worlds,
poses biased to have targets in view, the renderer's boxes as labels) and
writes an ultralytics dataset: ``images/{train,val}/NNNNN.png``, one label file
per image ``labels/{train,val}/NNNNN.txt`` (a line ``class cx cy w h`` per
target at least ``MIN_VISIBLE`` visible, normalised to the frame; an empty file
for a frame with none) and ``data.yaml``. Train a YOLO model on it from its
yaml config (no downloaded weights) and use it in the loop through
:class:`reload.sim.yolo.YoloFramesDetector`::

    from ultralytics import YOLO
    YOLO("yolov8n.yaml").train(data="yolo-frames/data.yaml", imgsz=64, epochs=50)
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from reload.sim.params import SimParams
from reload.train.frames_detector import sample_frame


def yolo_label_lines(boxes: np.ndarray, classes: np.ndarray, positive: np.ndarray,
                     size: int) -> list[str]:
    """One frame's YOLO label lines: ``class cx cy w h``, normalised to ``size``."""
    lines = []
    for b, c, q in zip(boxes, classes, positive, strict=True):
        if q:
            x0, y0, x1, y1 = np.clip(np.asarray(b, float), 0, size) / size
            lines.append(f"{int(c)} {(x0 + x1) / 2:.6f} {(y0 + y1) / 2:.6f} "
                         f"{x1 - x0:.6f} {y1 - y0:.6f}")
    return lines


def write_yolo_dataset(out_dir: str | Path, n: int, seed: int = 0,
                       params: SimParams = SimParams(), val_share: float = 0.2,
                       chunk: int = 256) -> Path:
    """Write ``n`` labelled frames under ``out_dir`` (module docstring); returns the
    path of ``data.yaml``. The frames come from ``seed`` (its own key stream, apart
    from the box detector's training keys of the same seed)."""
    from PIL import Image  # Pillow ships with matplotlib, a dependency

    if n < 2:
        raise ValueError(f"write_yolo_dataset: n ({n}) must be >= 2 (a train and a val frame)")
    out = Path(out_dir)
    draw = jax.jit(jax.vmap(lambda k: sample_frame(k, params)))
    n_val = min(n - 1, max(1, int(round(n * val_share))))
    key = jax.random.fold_in(jax.random.PRNGKey(seed), 0x7010)
    i = 0
    for k in jax.random.split(key, -(-n // chunk)):
        rgb, boxes, cls, pos, _, _, _ = jax.device_get(draw(jax.random.split(k, chunk)))
        for j in range(min(chunk, n - i)):
            split = "val" if i < n_val else "train"
            (out / "images" / split).mkdir(parents=True, exist_ok=True)
            (out / "labels" / split).mkdir(parents=True, exist_ok=True)
            img = np.clip(np.rint(rgb[j] * 255.0), 0, 255).astype(np.uint8)
            Image.fromarray(img).save(out / "images" / split / f"{i:05d}.png")
            lines = yolo_label_lines(boxes[j], cls[j], pos[j], params.frame_size)
            (out / "labels" / split / f"{i:05d}.txt").write_text(
                "".join(ln + "\n" for ln in lines))
            i += 1
    names = [f"path: {out.resolve()}", "train: images/train", "val: images/val", "names:"]
    names += [f"  {c}: {name}" for c, name in enumerate(params.class_names)]
    data = out / "data.yaml"
    data.write_text("\n".join(names) + "\n")
    return data
