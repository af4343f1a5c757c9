"""Boxes, labels and scores drawn on a camera frame: :func:`draw_detections`.

It takes any boxes (the renderer's true ones, :func:`reload.sim.frames.render_frame`,
or a detector's), so a detector's output plugs straight in::

    img = draw_detections(frame.rgb, boxes, labels, scores, class_names=params.class_names,
                          size=320)  # (320, 320, 3) uint8

Each box is outlined in its class's colour (:func:`reload.render.icons.class_color`)
with a tag "name 0.87" (the score to two decimals; no number when ``scores`` is
None). The frame is enlarged to ``size`` pixels by pixel repetition (nearest
neighbour, so the pixels the detector sees stay visible) before the outlines are
drawn, so the lines and tags stay sharp.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from reload.render import icons  # noqa: E402

_FONTS: dict[int, pygame.font.Font] = {}


def _font(px: int) -> pygame.font.Font:
    if px not in _FONTS:
        pygame.font.init()
        _FONTS[px] = pygame.font.Font(None, px)
    return _FONTS[px]


def to_uint8(rgb) -> np.ndarray:
    """An (H, W, 3) image as uint8: floats are taken in [0, 1], uint8 as they are."""
    a = np.asarray(rgb)
    if a.dtype == np.uint8:
        return a
    return (np.clip(a, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def draw_detections(rgb, boxes, labels, scores=None, *,
                    class_names: Sequence[str] | None = None, size: int | None = None,
                    font_px: int = 16) -> np.ndarray:
    """``rgb`` ((S, S, 3) floats in [0, 1] or uint8) enlarged to ``size`` pixels (by
    default S), with ``boxes`` ((K, 4) x0, y0, x1, y1 in ``rgb``'s pixels) outlined,
    each tagged with ``labels`` (K class ids, named by ``class_names``) and
    ``scores`` (K numbers, or None). Returns an (size, size, 3) uint8 array."""
    img = to_uint8(rgb)
    h, w = img.shape[:2]
    size = int(size or max(h, w))
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    labels = np.asarray(labels).reshape(-1).astype(int)
    if len(labels) != len(boxes):
        raise ValueError(f"draw_detections: {len(boxes)} boxes but {len(labels)} labels")
    if scores is not None:
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        if len(scores) != len(boxes):
            raise ValueError(f"draw_detections: {len(boxes)} boxes but {len(scores)} scores")
    sy, sx = size / h, size / w
    rows = np.minimum((np.arange(size) / sy).astype(int), h - 1)
    cols = np.minimum((np.arange(size) / sx).astype(int), w - 1)
    big = np.ascontiguousarray(img[rows][:, cols])
    surf = pygame.surfarray.make_surface(big.transpose(1, 0, 2))
    font = _font(font_px)
    for k, (x0, y0, x1, y1) in enumerate(boxes):
        color = icons.class_color(labels[k])
        rect = pygame.Rect(round(x0 * sx), round(y0 * sy), max(1, round((x1 - x0) * sx)),
                           max(1, round((y1 - y0) * sy)))
        pygame.draw.rect(surf, color, rect, 2)
        name = (class_names[labels[k]] if class_names is not None and
                0 <= labels[k] < len(class_names) else str(labels[k]))
        text = name if scores is None else f"{name} {scores[k]:.2f}"
        tag = font.render(text, True, icons.WHITE)
        ty = rect.top - tag.get_height() - 1 if rect.top >= tag.get_height() + 1 else rect.top + 1
        back = pygame.Rect(rect.left, ty, tag.get_width() + 4, tag.get_height())
        back.clamp_ip(surf.get_rect())
        pygame.draw.rect(surf, color, back)
        surf.blit(tag, (back.left + 2, back.top))
    return np.ascontiguousarray(pygame.surfarray.array3d(surf).transpose(1, 0, 2))


def true_detections(frame, class_ids) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The renderer's labels as detections: the (boxes, labels, scores) of the target
    slots with a visible part, the score their visible fraction (the stand-in until a
    detector's boxes are drawn)."""
    visible = np.asarray(frame.visible)
    keep = visible > 0
    return (np.asarray(frame.boxes)[keep], np.asarray(class_ids).astype(int)[keep],
            visible[keep])
