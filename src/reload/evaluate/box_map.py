"""Mean average precision of boxes (mAP@IoU), overall and by a ground-truth attribute.

Pascal VOC's all-point AP: per class, the detections of every frame sorted by
score, each matched greedily to the unmatched ground-truth box of its class
with the highest IoU (at least the threshold) in its frame; AP is the area
under the precision-recall curve made monotone; mAP is the mean over the
classes that have ground truth.

By bin (distance, viewing angle): the detections are matched once, on all the
ground truth. Within a bin, a detection matched to a box of the bin is a true
positive and one matched to a box outside the bin is ignored. An unmatched one
(a false detection) has no distance or angle of its own, so it counts in every
bin as a fraction of a false positive: the bin's share of its class's boxes to
find. A detector whose false detections fall like its targets then has the
same precision in every bin, and the bins' false positives add up to the
overall count. Ground truth marked ``ignore`` (a target barely visible) is
matched like the rest, but its detections are ignored and it is not counted as
a box to find.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Matched:
    """Detections after matching (D of them) and the ground truth (G boxes)."""

    det_class: np.ndarray  # (D,) int
    det_score: np.ndarray  # (D,) float
    det_gt: np.ndarray     # (D,) int, the ground-truth box matched, -1 for none
    gt_class: np.ndarray   # (G,) int
    gt_ignore: np.ndarray  # (G,) bool


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(A, 4)``, ``(B, 4)`` boxes ``x0, y0, x1, y1`` -> ``(A, B)`` IoU."""
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = lambda r: np.clip(r[:, 2] - r[:, 0], 0, None) * np.clip(r[:, 3] - r[:, 1], 0, None)  # noqa: E731
    union = area(a)[:, None] + area(b)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def match(frames: list[tuple[np.ndarray, ...]], threshold: float = 0.5) -> Matched:
    """Match every frame's detections to its ground truth. Each frame is
    ``(det_boxes (D, 4), det_class (D,), det_score (D,), gt_boxes (G, 4),
    gt_class (G,), gt_ignore (G,))``; ground-truth indices run over all frames."""
    dc, ds, dg, gc, gi = [], [], [], [], []
    offset = 0
    for db, dcl, dsc, gb, gcl, gig in frames:
        order = np.argsort(-dsc, kind="stable")
        used = np.zeros(len(gb), bool)
        ov = iou(db, gb) if len(db) and len(gb) else np.zeros((len(db), len(gb)))
        got = np.full(len(db), -1)
        for d in order:
            cand = np.where((gcl == dcl[d]) & ~used & (ov[d] >= threshold))[0]
            if len(cand):
                g = cand[np.argmax(ov[d, cand])]
                used[g] = True
                got[d] = offset + g
        dc.append(dcl)
        ds.append(dsc)
        dg.append(got)
        gc.append(gcl)
        gi.append(gig)
        offset += len(gb)
    cat = lambda xs, t: np.concatenate(xs).astype(t) if xs else np.zeros(0, t)  # noqa: E731
    return Matched(cat(dc, int), cat(ds, float), cat(dg, int), cat(gc, int), cat(gi, bool))


def average_precision(tp: np.ndarray, n_gt: int, fp: np.ndarray | None = None) -> float:
    """All-point AP of detections already sorted by score (``tp``: 1 true, 0 false;
    ``fp``: each detection's weight as a false positive, default ``1 - tp``)."""
    if n_gt == 0:
        return float("nan")
    fp = 1.0 - tp if fp is None else fp
    ctp = np.cumsum(tp)
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + np.cumsum(fp), 1e-12)
    r = np.concatenate([[0.0], recall, [recall[-1] if len(tp) else 0.0]])
    p = np.concatenate([[1.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    return float(np.sum((r[1:] - r[:-1]) * p[1:]))


def mean_ap(m: Matched, in_bin: np.ndarray | None = None, num_classes: int | None = None
            ) -> tuple[float, int]:
    """``(mAP, ground-truth boxes counted)`` over the ground truth where ``in_bin``
    (all if None; module docstring for the rules)."""
    g = len(m.gt_class)
    inside = np.ones(g, bool) if in_bin is None else np.asarray(in_bin, bool)
    counted = inside & ~m.gt_ignore
    matched = m.det_gt >= 0
    gt_of = np.where(matched, m.det_gt, 0)
    tp = matched & counted[gt_of] if g else np.zeros(len(m.det_gt), bool)
    keep = ~matched | tp
    classes = range(num_classes) if num_classes else np.unique(m.gt_class)
    aps = []
    for c in classes:
        n_gt = int(np.sum(counted & (m.gt_class == c)))
        if n_gt == 0:
            continue
        share = n_gt / max(int(np.sum(~m.gt_ignore & (m.gt_class == c))), 1)
        sel = keep & (m.det_class == c)
        order = np.argsort(-m.det_score[sel], kind="stable")
        t = tp[sel][order].astype(float)
        false = (~matched[sel][order]).astype(float) * share
        aps.append(average_precision(t, n_gt, false))
    return (float(np.mean(aps)) if aps else float("nan")), int(counted.sum())
