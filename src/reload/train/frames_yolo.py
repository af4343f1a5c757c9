"""The box detector's frames in YOLO format, and ``reload detector train --model yolo``.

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

:func:`train_yolo` does all of it (the ``yolo`` extra: ultralytics and torch): it
writes the frames, trains a model built from its yaml config (no downloaded
weights), copies the weights to the file asked for, measures their mAP@0.5 on
held-out frames exactly as the box detector's (the same frames for the same
seed, :func:`reload.train.frames_detector.evaluate_detect`) and writes the
provenance beside them. Use the weights with ``-e detector=yolo-frames:PATH``.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from reload import provenance
from reload.fileio import atomic_write_bytes, atomic_write_json
from reload.progress import line_sayer
from reload.sim.params import SimParams
from reload.sim.yolo import YoloFramesDetector, offline
from reload.train.frames_detector import (
    EVAL_THRESHOLD,
    FramesTrainResult,
    evaluate_detect,
    sample_frame,
)

#: the model's yaml config (ultralytics builds it from scratch: no weights fetched)
DEFAULT_MODEL = "yolov8n.yaml"
#: ultralytics' augmentations for these frames: no mosaic (it would shrink 64-pixel
#: frames' targets to a few pixels); its other defaults kept
AUGMENT = {"mosaic": 0.0}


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


def _ultralytics():
    offline()
    try:
        import torch
        from ultralytics import YOLO
    except ImportError:
        raise ValueError("--model yolo needs ultralytics: pip install 'reload[yolo]'") from None
    return torch, YOLO


def train_yolo(out: str | Path, *, frames: int = 10_000, epochs: int = 15, batch: int = 64,
               seed: int = 0, model: str = DEFAULT_MODEL, eval_frames: int = 1024,
               params: SimParams = SimParams(), progress: bool | Callable[[str], None] = True,
               command: str | None = None) -> FramesTrainResult:
    """Train an ultralytics YOLO model on ``frames`` camera frames (module
    docstring) and write its weights to ``out`` (a ``.pt``), with the provenance
    beside it (``.json``: command, sizes, held-out mAP@0.5 overall, by distance
    and by angle, sha256, versions, machine). The frames and ultralytics' run go
    in ``OUT-work/`` beside it."""
    if frames < 2 or epochs < 1 or batch < 1 or eval_frames < 1:
        raise ValueError(f"train_yolo: frames ({frames}) must be >= 2, epochs ({epochs}), "
                         f"batch ({batch}) and eval_frames ({eval_frames}) >= 1")
    out = Path(out)
    if out.suffix != ".pt":
        raise ValueError(f"YOLO weights file {str(out)!r}: the name must end in .pt")
    torch, YOLO = _ultralytics()
    say = line_sayer(progress)
    work = out.with_name(out.stem + "-work")
    t0 = time.perf_counter()
    data = write_yolo_dataset(work / "dataset", frames, seed=seed, params=params)
    say(f"[detector] yolo: {frames} frames ({params.frame_size}x{params.frame_size}) in "
        f"{work / 'dataset'} ({time.perf_counter() - t0:.0f} s); training {model} for "
        f"{epochs} epochs of batch {batch}, seed {seed}")
    t0 = time.perf_counter()
    yolo = YOLO(model)
    yolo.train(data=str(data), imgsz=params.frame_size, epochs=epochs, batch=batch,
               device="cpu", workers=min(2, torch.get_num_threads()), seed=seed,
               deterministic=True, project=str(work / "runs"), name="train", exist_ok=True,
               plots=False, val=False, amp=False, verbose=False, **AUGMENT)
    train_s = time.perf_counter() - t0
    weights = Path(yolo.trainer.last)  # no validation each epoch: the last is the model
    data_bytes = weights.read_bytes()
    atomic_write_bytes(out, data_bytes)
    det = YoloFramesDetector(out, conf=EVAL_THRESHOLD)  # the PR curve's tail, as evaluate's
    k_test = jax.random.split(jax.random.PRNGKey(seed), 3)[2]  # the box detector's
    ev = evaluate_detect(lambda rgb: jax.vmap(lambda f: det.boxes(f, params))(rgb),
                         params, k_test, eval_frames)
    say(f"[detector] held-out mAP@0.5 {ev['map50']:.3f} on {ev['frames']} frames "
        f"({ev['boxes']} boxes); {train_s:.0f} s of training")
    summary: dict[str, Any] = {"map50": ev["map50"], "eval": ev, "train_s": round(train_s, 1)}
    prov = out.with_suffix(".json")
    atomic_write_json(prov, {
        "what": f"ultralytics YOLO weights ({model} from its config; detector=yolo-frames)",
        "command": command or f"reload detector train --model yolo --frames {frames} "
                              f"--epochs {epochs} --batch {batch} --seed {seed} --out {out}",
        "seed": seed, "frames": frames, "epochs": epochs, "batch": batch, "model": model,
        "augment": AUGMENT, "frame_size": params.frame_size, **summary,
        "weights_sha256": hashlib.sha256(data_bytes).hexdigest(),
        "weights_bytes": len(data_bytes),
        "versions": provenance.versions(provenance.TRAINING_PACKAGES + ("ultralytics",)),
        "machine": provenance.machine(),
    })
    say(f"[detector] wrote {out} ({len(data_bytes) / 2**20:.1f} MiB) and {prov}")
    return FramesTrainResult(out, prov, summary)
