"""Per-class target icons, drawn procedurally with pygame primitives.

Every class of the default detector (apple, carrot, cat, dog, person, chair,
tv-monitor, potted-plant, book, coffee-mug) has a small pictogram of its own;
any other class name gets a regular polygon with as many sides as ``3 + id % 6``
and its class number, so that custom class lists still look distinct. No image
files are involved: everything is made of circles, polygons and lines scaled to
the target's radius.

:func:`draw_target` adds what the simulator needs on top of the pictogram: the
target's disc in its class colour, a ring that turns green while the target is
in view, an arrow for its facing direction and a badge with its index.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pygame

Color = tuple[int, int, int]

# One colour per class (a colour-blind friendly qualitative palette, Okabe-Ito
# plus four extra), reused by the confidence histograms and the figures.
CLASS_COLORS: tuple[Color, ...] = (
    (213, 94, 0),  # vermillion
    (230, 159, 0),  # orange
    (86, 180, 233),  # sky blue
    (0, 158, 115),  # bluish green
    (204, 121, 167),  # reddish purple
    (0, 114, 178),  # blue
    (120, 120, 120),  # grey
    (110, 160, 50),  # olive green
    (140, 90, 60),  # brown
    (160, 80, 200),  # violet
)

INK: Color = (30, 30, 30)
WHITE: Color = (255, 255, 255)
IN_VIEW: Color = (0, 170, 70)


def class_color(class_id: int) -> Color:
    return CLASS_COLORS[int(class_id) % len(CLASS_COLORS)]


def _pt(cx: float, cy: float, r: float, u: float, v: float) -> tuple[int, int]:
    """A point at (u, v) in units of the icon radius from the centre (v down)."""
    return (round(cx + u * r), round(cy + v * r))


def _lw(r: float, k: float = 0.08) -> int:
    return max(1, round(k * r))


def _apple(s, cx, cy, r):
    pygame.draw.circle(s, (200, 30, 30), _pt(cx, cy, r, 0, 0.12), round(0.55 * r))
    pygame.draw.line(s, (90, 60, 20), _pt(cx, cy, r, 0, -0.35), _pt(cx, cy, r, 0.08, -0.7),
                     _lw(r, 0.1))
    pygame.draw.ellipse(s, (40, 150, 40), pygame.Rect(*_pt(cx, cy, r, 0.1, -0.75),
                                                       round(0.4 * r), round(0.22 * r)))


def _carrot(s, cx, cy, r):
    pygame.draw.polygon(s, (240, 130, 20), [_pt(cx, cy, r, -0.3, -0.35),
                                            _pt(cx, cy, r, 0.3, -0.35),
                                            _pt(cx, cy, r, 0, 0.75)])
    for du in (-0.18, 0.0, 0.18):
        pygame.draw.line(s, (40, 150, 40), _pt(cx, cy, r, du * 0.5, -0.35),
                         _pt(cx, cy, r, du, -0.75), _lw(r, 0.1))


def _cat(s, cx, cy, r):
    face = (90, 90, 90)
    pygame.draw.polygon(s, face, [_pt(cx, cy, r, -0.55, -0.1), _pt(cx, cy, r, -0.45, -0.7),
                                  _pt(cx, cy, r, -0.1, -0.4)])
    pygame.draw.polygon(s, face, [_pt(cx, cy, r, 0.55, -0.1), _pt(cx, cy, r, 0.45, -0.7),
                                  _pt(cx, cy, r, 0.1, -0.4)])
    pygame.draw.circle(s, face, _pt(cx, cy, r, 0, 0.1), round(0.5 * r))
    for u in (-0.2, 0.2):
        pygame.draw.circle(s, (250, 220, 60), _pt(cx, cy, r, u, 0.0), max(1, round(0.09 * r)))
    for u in (-1, 1):  # whiskers
        pygame.draw.line(s, WHITE, _pt(cx, cy, r, 0.1 * u, 0.28), _pt(cx, cy, r, 0.55 * u, 0.22),
                         1)


def _dog(s, cx, cy, r):
    face = (170, 120, 70)
    pygame.draw.circle(s, face, _pt(cx, cy, r, 0, 0.05), round(0.48 * r))
    for u in (-1, 1):  # floppy ears
        pygame.draw.ellipse(s, (110, 70, 40), pygame.Rect(*_pt(cx, cy, r, 0.3 * u - 0.15 - 0.05 * u,
                                                                 -0.5),
                                                           round(0.3 * r), round(0.7 * r)))
    pygame.draw.circle(s, INK, _pt(cx, cy, r, 0, 0.25), max(1, round(0.12 * r)))
    for u in (-0.18, 0.18):
        pygame.draw.circle(s, INK, _pt(cx, cy, r, u, -0.05), max(1, round(0.07 * r)))


def _person(s, cx, cy, r):
    c = (50, 50, 120)
    pygame.draw.circle(s, c, _pt(cx, cy, r, 0, -0.45), round(0.22 * r))
    pygame.draw.polygon(s, c, [_pt(cx, cy, r, -0.4, 0.7), _pt(cx, cy, r, -0.3, -0.15),
                               _pt(cx, cy, r, 0.3, -0.15), _pt(cx, cy, r, 0.4, 0.7)])


def _chair(s, cx, cy, r):
    c = (120, 75, 35)
    w = _lw(r, 0.12)
    pygame.draw.line(s, c, _pt(cx, cy, r, -0.35, -0.7), _pt(cx, cy, r, -0.35, 0.7), w)  # back
    pygame.draw.line(s, c, _pt(cx, cy, r, -0.35, 0.1), _pt(cx, cy, r, 0.4, 0.1), w)  # seat
    pygame.draw.line(s, c, _pt(cx, cy, r, 0.35, 0.1), _pt(cx, cy, r, 0.35, 0.7), w)  # leg


def _tv(s, cx, cy, r):
    pygame.draw.rect(s, (40, 40, 40), pygame.Rect(*_pt(cx, cy, r, -0.62, -0.5),
                                                  round(1.24 * r), round(0.8 * r)))
    pygame.draw.rect(s, (120, 190, 240), pygame.Rect(*_pt(cx, cy, r, -0.5, -0.4),
                                                     round(1.0 * r), round(0.6 * r)))
    pygame.draw.line(s, (40, 40, 40), _pt(cx, cy, r, 0, 0.3), _pt(cx, cy, r, 0, 0.6), _lw(r))
    pygame.draw.line(s, (40, 40, 40), _pt(cx, cy, r, -0.3, 0.62), _pt(cx, cy, r, 0.3, 0.62),
                     _lw(r, 0.1))


def _plant(s, cx, cy, r):
    pygame.draw.polygon(s, (180, 90, 40), [_pt(cx, cy, r, -0.35, 0.2), _pt(cx, cy, r, 0.35, 0.2),
                                           _pt(cx, cy, r, 0.25, 0.72),
                                           _pt(cx, cy, r, -0.25, 0.72)])
    g = (40, 140, 50)
    pygame.draw.ellipse(s, g, pygame.Rect(*_pt(cx, cy, r, -0.12, -0.75), round(0.24 * r),
                                          round(0.9 * r)))
    pygame.draw.ellipse(s, g, pygame.Rect(*_pt(cx, cy, r, -0.6, -0.35), round(0.55 * r),
                                          round(0.3 * r)))
    pygame.draw.ellipse(s, g, pygame.Rect(*_pt(cx, cy, r, 0.05, -0.35), round(0.55 * r),
                                          round(0.3 * r)))


def _book(s, cx, cy, r):
    pygame.draw.rect(s, (30, 80, 160), pygame.Rect(*_pt(cx, cy, r, -0.45, -0.6),
                                                   round(0.9 * r), round(1.2 * r)))
    pygame.draw.rect(s, (15, 40, 90), pygame.Rect(*_pt(cx, cy, r, -0.45, -0.6),
                                                  round(0.18 * r), round(1.2 * r)))
    for v in (-0.3, -0.1):
        pygame.draw.line(s, WHITE, _pt(cx, cy, r, -0.15, v), _pt(cx, cy, r, 0.3, v), 1)


def _mug(s, cx, cy, r):
    c = (245, 245, 245)
    pygame.draw.circle(s, INK, _pt(cx, cy, r, 0.38, 0.05), round(0.28 * r), _lw(r, 0.12))
    pygame.draw.rect(s, c, pygame.Rect(*_pt(cx, cy, r, -0.5, -0.45), round(0.85 * r),
                                       round(1.0 * r)))
    pygame.draw.rect(s, INK, pygame.Rect(*_pt(cx, cy, r, -0.5, -0.45), round(0.85 * r),
                                         round(1.0 * r)), 1)
    pygame.draw.rect(s, (110, 60, 20), pygame.Rect(*_pt(cx, cy, r, -0.45, -0.4), round(0.75 * r),
                                                   round(0.18 * r)))


_DRAWERS: dict[str, Callable] = {
    "apple": _apple, "carrot": _carrot, "cat": _cat, "dog": _dog, "person": _person,
    "chair": _chair, "tv-monitor": _tv, "potted-plant": _plant, "book": _book,
    "coffee-mug": _mug,
}


def _generic(s, cx, cy, r, class_id: int, font: pygame.font.Font | None):
    sides = 3 + class_id % 6
    pts = [_pt(cx, cy, r, 0.6 * math.sin(2 * math.pi * k / sides),
               -0.6 * math.cos(2 * math.pi * k / sides)) for k in range(sides)]
    pygame.draw.polygon(s, INK, pts, _lw(r, 0.1))
    if font is not None:
        img = font.render(str(class_id), True, INK)
        s.blit(img, img.get_rect(center=(round(cx), round(cy))))


def draw_icon(surface: pygame.Surface, class_id: int, class_name: str, center: tuple[float, float],
              radius: float, font: pygame.font.Font | None = None) -> None:
    """Draw the pictogram of one class inside a circle of ``radius`` pixels."""
    cx, cy = float(center[0]), float(center[1])
    radius = float(radius)
    fn = _DRAWERS.get(class_name)
    if fn is None:
        _generic(surface, cx, cy, radius, int(class_id), font)
    else:
        fn(surface, cx, cy, radius)


def wedge(center: tuple[float, float], heading_deg: float, r: float, tip: float, base: float,
          half_width: float) -> list[tuple[float, float]]:
    """Screen points of a triangle pointing along ``heading_deg`` (world degrees,
    counter-clockwise; screen y points down): its tip ``tip * r`` from ``center``,
    its base ``base * r`` from it and ``half_width * r`` to each side."""
    a = math.radians(heading_deg)
    ux, uy = math.cos(a), -math.sin(a)
    px, py = -uy, ux
    cx, cy = center
    bx, by = cx + ux * base * r, cy + uy * base * r
    w = half_width * r
    return [(cx + ux * tip * r, cy + uy * tip * r), (bx + px * w, by + py * w),
            (bx - px * w, by - py * w)]


def draw_target(surface: pygame.Surface, *, center: tuple[float, float], radius: float,
                facing_deg: float, class_id: int, class_name: str, index: int, in_view: bool,
                font: pygame.font.Font, badge: bool = True) -> None:
    """A whole target: disc, class icon, in-view ring, facing arrow, index badge
    (``badge=False`` leaves the badge for :func:`draw_badge`, to draw it on top).

    ``facing_deg`` is the world heading (counter-clockwise from +x, y up); the
    screen's y axis points down, so the arrow's screen direction is (cos, -sin).
    """
    cx, cy = float(center[0]), float(center[1])
    r = max(4.0, float(radius))
    base = class_color(class_id)
    light = tuple(int(255 - 0.35 * (255 - c)) for c in base)
    pygame.draw.circle(surface, light, (round(cx), round(cy)), round(r))
    draw_icon(surface, class_id, class_name, (cx, cy), 0.8 * r, font)
    ring = IN_VIEW if in_view else base
    pygame.draw.circle(surface, ring, (round(cx), round(cy)), round(r), 4 if in_view else 2)
    # facing direction: an arrow from the rim outwards
    a = math.radians(facing_deg)
    ux, uy = math.cos(a), -math.sin(a)
    pygame.draw.line(surface, INK, (round(cx + ux * r), round(cy + uy * r)),
                     (round(cx + ux * 1.25 * r), round(cy + uy * 1.25 * r)), 3)
    pygame.draw.polygon(surface, INK, wedge((cx, cy), facing_deg, r, 1.55, 1.2, 0.28))
    if badge:
        draw_badge(surface, center=(cx, cy), radius=r, index=index, font=font)


def draw_badge(surface: pygame.Surface, *, center: tuple[float, float], radius: float,
               index: int, font: pygame.font.Font) -> None:
    """The target's index in a dark disc at its upper left."""
    cx, cy, r = float(center[0]), float(center[1]), max(4.0, float(radius))
    bx, by = round(cx - 0.8 * r), round(cy - 0.8 * r)
    br = max(7, round(0.32 * r))
    pygame.draw.circle(surface, INK, (bx, by), br)
    img = font.render(str(index), True, WHITE)
    surface.blit(img, img.get_rect(center=(bx, by)))
