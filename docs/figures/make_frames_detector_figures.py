"""The box detector's figures (docs/detector.md, "The box detector on camera frames").

    PYTHONPATH=src python docs/figures/make_frames_detector_figures.py \
        [--weights W] [--frames 2048] [--out docs/figures] [--yolo YOLO.pt]

From held-out frames (drawn like training's, from key 4242, which training does
not use: it uses keys split from its seed), with the weights given (default:
the shipped ones):

- ``frames_detector_map.png``: mAP@0.5 by distance and by viewing angle, with the
  number of boxes to find in each bin;
- ``frames_detector_samples.png``: sample frames with the true boxes (white) and
  the detector's boxes (yellow: top class and score);
- on stdout, the tables of docs/detector.md.

With ``--yolo YOLO.pt`` (``reload detector train --model yolo``; the yolo extra),
the same for that YOLO model on the same frames, as ``frames_yolo_map.png`` and
``frames_yolo_samples.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from reload.sim import boxnet  # noqa: E402
from reload.sim.frames_detector import FramesDetector  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402
from reload.train.frames_detector import (  # noqa: E402
    EVAL_THRESHOLD,
    evaluate,
    evaluate_detect,
    sample_frame,
)

P = SimParams()
KEY = 4242


def map_figure(ev: dict, path: Path, title: str = "Box detector") -> None:
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, rows, what in ((axes[0], ev["by_distance"], "distance (world units)"),
                           (axes[1], ev["by_angle"], "viewing angle off the front (degrees)")):
        labels = [f"{r['lo']:.0f}-{r['hi']:.0f}" for r in rows]
        vals = [0.0 if np.isnan(r["map50"]) else r["map50"] for r in rows]
        bars = ax.bar(labels, vals, color="#4878a8")
        for b, r in zip(bars, rows, strict=True):
            ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 0.01, f"n={r['boxes']}",
                    ha="center", fontsize=8)
        ax.axhline(ev["map50"], color="k", ls="--", lw=1, label=f"all: {ev['map50']:.3f}")
        ax.set_xlabel(what)
        ax.tick_params(axis="x", labelsize=8, labelrotation=30)  # 7 distance bins: no overlap
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_ylabel("mAP@0.5")
    axes[0].set_ylim(0, 1)
    fig.suptitle(f"{title}, {ev['frames']} held-out frames ({ev['boxes']} boxes)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def samples_figure(det: FramesDetector, path: Path, n: int = 12) -> None:
    names = P.class_names
    fig, axes = plt.subplots(2, n // 2, figsize=(2.0 * n // 2, 4.4))
    keys = jax.random.split(jax.random.PRNGKey(KEY + 1), n)
    for ax, k in zip(axes.flat, keys, strict=True):
        rgb, boxes, _, pos, _, _, _ = jax.device_get(sample_frame(k, P))
        d = jax.device_get(det.boxes(rgb, P))
        ax.imshow(rgb)
        for b, q in zip(boxes, pos, strict=True):
            if q:
                ax.add_patch(plt.Rectangle((b[0], b[1]), b[2] - b[0], b[3] - b[1],
                                           fill=False, color="w", lw=1))
        for b, s, v in zip(d.boxes, d.scores, d.valid, strict=True):
            if v:
                ax.add_patch(plt.Rectangle((b[0], b[1]), b[2] - b[0], b[3] - b[1],
                                           fill=False, color="y", lw=1, ls="--"))
                ax.text(b[0], b[1] - 1, f"{names[int(s.argmax())]} {s.max():.2f}",
                        color="y", fontsize=6)
        ax.set_xlim(0, P.frame_size)
        ax.set_ylim(P.frame_size, 0)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def report(ev: dict) -> None:
    print(json.dumps({k: ev[k] for k in ("frames", "boxes", "map50")}))
    for what in ("by_distance", "by_angle"):
        print(f"\n| {what.replace('_', ' ')} | mAP@0.5 | boxes |\n| --- | --- | --- |")
        for r in ev[what]:
            print(f"| {r['lo']:.0f}-{r['hi']:.0f} | {r['map50']:.3f} | {r['boxes']} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=str(boxnet.DEFAULT_WEIGHTS))
    ap.add_argument("--frames", type=int, default=2048)
    ap.add_argument("--out", default=str(Path(__file__).parent))
    ap.add_argument("--yolo", default=None, help="also a YOLO model's weights (.pt)")
    args = ap.parse_args()
    out = Path(args.out)
    w = boxnet.load_weights(args.weights)
    ev = evaluate(w.params, w.model, P, jax.random.PRNGKey(KEY), args.frames)
    report(ev)
    map_figure(ev, out / "frames_detector_map.png")
    samples_figure(FramesDetector(args.weights, name="frames-figure"),
                   out / "frames_detector_samples.png")
    if args.yolo:
        from reload.sim.yolo import YoloFramesDetector

        low = YoloFramesDetector(args.yolo, conf=EVAL_THRESHOLD)  # evaluate's threshold
        ev = evaluate_detect(lambda rgb: jax.vmap(lambda f: low.boxes(f, P))(rgb), P,
                             jax.random.PRNGKey(KEY), args.frames)
        print("\nYOLO:")
        report(ev)
        map_figure(ev, out / "frames_yolo_map.png", "YOLOv8n")
        samples_figure(YoloFramesDetector(args.yolo), out / "frames_yolo_samples.png")


if __name__ == "__main__":
    main()
