"""A pygame renderer for SimpleSim: a window (``"human"``) or frames (``"rgb_array"``).

The frame is ``HEIGHT x WIDTH`` pixels: on the left the world (square, y up, so
it is flipped onto pygame's y-down screen), on the right a scoreboard and a
panel of per-target confidence histograms (the thesis's fig. 4.3). With
``camera=True`` a column of ``CAMERA_W`` pixels between them shows the robot's
first-person camera frame of the whole scene (:mod:`reload.sim.frames`) with boxes
and scores drawn on it (:func:`reload.render.detections.draw_detections`; the
renderer's true boxes, scored by their visible fraction, unless ``detections`` is
given), and below it what the camera sees of each target
(:mod:`reload.sim.camera`)::

    r = SimRenderer(params, mode="rgb_array")
    frame = r.draw(state, info=info, reward=reward, trail=[(x, y), ...])  # (H, W, 3) uint8
    r.close()

World layer, bottom to top: background and grid, walls, the FOV cone (opaque,
``COLORS["fov"]``), the trail of past positions, the targets (per-class icons
with index and facing arrow, a green ring while in view; with ``solid_targets`` a
thin circle of radius robot_radius + target_radius round each, the keep-out zone of
the robot's centre; with ``known_targets=False`` a target not yet seen is greyed
out with a "?"), the robot (a ring of
``COLORS["robot"]`` with a solid hub at its centre and a heading wedge; index
badges go on top). ``state`` may hold NumPy or JAX arrays.

Headless use: set ``SDL_VIDEODRIVER=dummy`` (the ``rgb_array`` mode never opens
a window, so it needs no display at all).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from reload.render import icons  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402

WORLD_PX = 720  # side of the world view in pixels
PANEL_W = 400  # width of the scoreboard / histogram panel
WIDTH = WORLD_PX + PANEL_W  # 1120 = 70 * 16 (video encoders like multiples of 16)
HEIGHT = WORLD_PX  # 720
CAMERA_W = 320  # the camera column (``camera=True``), between the world and the panel
CAMERA_TILE = 112  # side of one target's camera image, in pixels
FIRST_PERSON = 300  # side of the first-person frame in the camera column, in pixels

COLORS: dict[str, tuple[int, int, int]] = {
    "background": (250, 250, 246),
    "grid": (225, 225, 218),
    "border": (60, 60, 60),
    "wall": (90, 90, 100),
    "fov": (255, 236, 150),
    "trail": (70, 110, 200),
    "robot": (30, 60, 160),
    "robot_nose": (255, 255, 255),
    "panel": (36, 38, 46),
    "text": (235, 235, 235),
    "dim": (150, 150, 160),
    "bar": (120, 125, 140),
    "good": (90, 200, 120),
    "keep_out": (150, 150, 160),
    "unknown": (205, 205, 205),
}

MODES = ("human", "rgb_array")


def _short(name: str) -> str:
    """A short axis label: the last part of a hyphenated name, at most 6 letters
    ("tv-monitor" -> "monito" is unhelpful, so two-letter first parts win)."""
    parts = name.split("-")
    if len(parts) > 1:
        name = parts[0] if len(parts[0]) <= 3 else parts[-1]
    return name[:6]


def _np(x: Any) -> np.ndarray:
    return np.asarray(x)


class SimRenderer:
    """Draw SimpleSim states. ``mode`` is ``"human"`` (a pygame window, paced to
    ``fps`` frames per second) or ``"rgb_array"`` (``draw`` returns the frame)."""

    def __init__(self, params: SimParams | None = None, mode: str = "human", fps: int = 15,
                 camera: bool = False, detections=None):
        if mode not in MODES:
            raise ValueError(f"SimRenderer: mode={mode!r} must be one of {MODES}")
        if not (isinstance(fps, (int, float)) and fps > 0):
            raise ValueError(f"SimRenderer: fps={fps!r} must be a positive number")
        self.params = params or SimParams()
        self.mode = mode
        self.fps = fps
        self.camera = bool(camera)
        self.width, self.height = WIDTH + (CAMERA_W if self.camera else 0), HEIGHT
        self._panel_x = WORLD_PX + (CAMERA_W if self.camera else 0)
        self._camera_fn = None
        self._frame_fn = None
        #: None (the true boxes) or a function ``(frame, state) -> (boxes, labels, scores)``
        #: of a :class:`reload.sim.frames.Frame`: what the first-person view draws
        self.detections = detections
        self.scale = WORLD_PX / self.params.world_size  # pixels per world unit
        pygame.font.init()
        self._window = None
        self._clock = None
        if mode == "human":
            pygame.display.init()
            self._window = pygame.display.set_mode((self.width, self.height))
            pygame.display.set_caption("ReLOaD SimpleSim")
            self._clock = pygame.time.Clock()
        self.surface = pygame.Surface((self.width, self.height))
        self._font = pygame.font.Font(None, 22)
        self._small = pygame.font.Font(None, 17)
        self._big = pygame.font.Font(None, 28)
        self._tiny = pygame.font.Font(None, 15)
        self.title = ""  # an optional caption under the header (policy, episode)
        self._badge = pygame.font.Font(None, max(14, round(0.7 * self.params.target_radius
                                                           * self.scale)))
        self._closed = False

    # -- coordinates ---------------------------------------------------------
    def world_to_px(self, x: float, y: float) -> tuple[float, float]:
        """Screen position (column, row) of a world point; world y is up."""
        return float(x) * self.scale, (self.params.world_size - float(y)) * self.scale

    # -- drawing -------------------------------------------------------------
    def draw(self, state, info: dict | None = None, reward: float = 0.0,
             trail: Sequence[tuple[float, float]] = (), message: str | None = None):
        """Draw one frame. Returns an (H, W, 3) uint8 array in ``rgb_array``
        mode, None in ``human`` mode (where the window is updated and the clock
        ticks). ``info`` is the last step's info (empty after a reset);
        ``message`` is an optional banner (for example "PAUSED")."""
        if self._closed:
            raise RuntimeError("SimRenderer.draw() called after close()")
        info = info or {}
        s = self.surface
        s.fill(COLORS["background"])
        self._draw_world(state, info, trail)
        self._draw_panel(state, info, float(reward))
        if self.camera:
            self._draw_camera(state, info)
        if message:
            img = self._big.render(message, True, (255, 255, 255))
            box = img.get_rect(center=(WORLD_PX // 2, 28)).inflate(24, 12)
            pygame.draw.rect(s, (180, 40, 40), box, border_radius=6)
            s.blit(img, img.get_rect(center=box.center))
        if self.mode == "human":
            self._window.blit(s, (0, 0))
            pygame.event.pump()
            pygame.display.flip()
            self._clock.tick(self.fps)
            return None
        # row-major RGB bytes are exactly an (H, W, 3) frame (surfarray would give
        # (W, H, 3) and a transposing copy, ten times slower)
        buf = pygame.image.tobytes(s, "RGB")
        return np.frombuffer(buf, np.uint8).reshape(self.height, self.width, 3).copy()

    def _draw_world(self, state, info: dict, trail) -> None:
        p, s, k = self.params, self.surface, self.scale
        s.set_clip(pygame.Rect(0, 0, WORLD_PX, WORLD_PX))
        for g in np.arange(100.0, p.world_size, 100.0):  # grid every 100 units
            x, _ = self.world_to_px(g, 0)
            _, y = self.world_to_px(0, g)
            pygame.draw.line(s, COLORS["grid"], (round(x), 0), (round(x), WORLD_PX))
            pygame.draw.line(s, COLORS["grid"], (0, round(y)), (WORLD_PX, round(y)))

        robot = _np(state.robot_pos).astype(float)
        heading = float(_np(state.robot_heading))
        rx, ry = self.world_to_px(*robot)
        # FOV cone: no range limit, so it reaches the edge of the world
        reach = 1.5 * WORLD_PX
        pts = [(rx, ry)]
        for a in np.linspace(heading - p.fov / 2, heading + p.fov / 2, 9):
            r = math.radians(a)
            pts.append((rx + reach * math.cos(r), ry - reach * math.sin(r)))
        pygame.draw.polygon(s, COLORS["fov"], pts)

        for w in _np(state.walls).reshape(-1, 4):
            if w[2] <= max(w[0], 0) or w[3] <= max(w[1], 0):
                continue  # a padding wall (zero area, outside the world): nothing to draw
            x0, y1 = self.world_to_px(w[0], w[1])
            x1, y0 = self.world_to_px(w[2], w[3])
            pygame.draw.rect(s, COLORS["wall"], pygame.Rect(round(x0), round(y0),
                                                            round(x1 - x0), round(y1 - y0)))

        if len(trail) >= 2:
            tp = [self.world_to_px(float(x), float(y)) for x, y in trail]
            pygame.draw.lines(s, COLORS["trail"], False, tp, 2)
        for x, y in list(trail)[:: max(1, len(trail) // 60)]:
            cx, cy = self.world_to_px(float(x), float(y))
            pygame.draw.circle(s, COLORS["trail"], (round(cx), round(cy)), 2)

        m = int(_np(state.num_targets))
        in_view = _np(info.get("in_view", np.zeros(p.max_targets, bool))).astype(bool)
        names = p.class_names
        tpos, thead, tcls = _np(state.target_pos), _np(state.target_heading), _np(
            state.target_class)
        known = self._known(state)
        if p.solid_targets:  # where the robot's centre cannot go
            for i in range(m):
                cx, cy = self.world_to_px(*tpos[i])
                pygame.draw.circle(s, COLORS["keep_out"], (round(cx), round(cy)),
                                   round((p.robot_radius + p.target_radius) * k), 1)
        for i in range(m):
            c = int(tcls[i])
            center = self.world_to_px(*tpos[i])
            icons.draw_target(s, center=center, radius=p.target_radius * k,
                              facing_deg=float(thead[i]), class_id=c, class_name=names[c],
                              index=i, in_view=bool(in_view[i]), font=self._badge,
                              badge=False)
            if p.solid_targets:
                pygame.draw.circle(s, icons.INK, (round(center[0]), round(center[1])),
                                   round(p.target_radius * k), 2)
            if not known[i]:
                self._grey_out(center, p.target_radius * k)

        # the robot: a thick ring with a solid hub and a heading wedge, so that a
        # target it drives over stays visible through it
        rr = p.robot_radius * k
        c = (round(rx), round(ry))
        pygame.draw.circle(s, COLORS["robot"], c, round(rr), max(3, round(0.24 * rr)))
        pygame.draw.circle(s, COLORS["robot"], c, max(3, round(0.3 * rr)))
        h = math.radians(heading)
        ux, uy = math.cos(h), -math.sin(h)
        pygame.draw.polygon(s, COLORS["robot"], icons.wedge((rx, ry), heading, rr, 1.15, 0.2, 0.3))
        pygame.draw.circle(s, COLORS["robot_nose"], (round(rx + ux * 0.62 * rr),
                                                     round(ry + uy * 0.62 * rr)),
                           max(2, round(0.09 * rr)))
        for i in range(m):  # index badges on top of everything
            icons.draw_badge(s, center=self.world_to_px(*tpos[i]), radius=p.target_radius * k,
                             index=i, font=self._badge)
        s.set_clip(None)
        pygame.draw.rect(s, COLORS["border"], pygame.Rect(0, 0, WORLD_PX, WORLD_PX), 2)

    def _known(self, state) -> np.ndarray:
        """(T,) bool: which targets the policy knows of (all, unless ``known_targets`` is
        False; a state without the field counts as all known)."""
        known = getattr(state, "target_known", None)
        if self.params.known_targets or known is None:
            return np.ones(self.params.max_targets, bool)
        return _np(known).astype(bool)

    def _grey_out(self, center: tuple[float, float], r: float) -> None:
        """Veil a target not yet seen (``known_targets=False``) in grey, with a "?"."""
        size = round(3.4 * r) + 4
        veil = pygame.Surface((size, size), pygame.SRCALPHA)
        c = (size // 2, size // 2)
        pygame.draw.circle(veil, (*COLORS["unknown"], 215), c, round(1.6 * r))
        img = self._badge.render("?", True, (110, 110, 110))
        veil.blit(img, img.get_rect(center=c))
        self.surface.blit(veil, veil.get_rect(center=(round(center[0]), round(center[1]))))

    def _text(self, txt: str, pos: tuple[int, int], font=None, color=None) -> int:
        font = font or self._font
        img = font.render(txt, True, color or COLORS["text"])
        self.surface.blit(img, pos)
        return img.get_height()

    def _draw_panel(self, state, info: dict, reward: float) -> None:
        p, s = self.params, self.surface
        x0 = self._panel_x
        pygame.draw.rect(s, COLORS["panel"], pygame.Rect(x0, 0, PANEL_W, HEIGHT))
        x = x0 + 14
        y = 10
        y += self._text("ReLOaD SimpleSim", (x, y), self._big) + 4
        if self.title:
            y += self._text(self.title, (x, y), self._small, COLORS["dim"]) + 4
        budget = int(_np(state.budget))
        b0 = max(1, int(_np(state.initial_budget)))
        t = int(_np(state.time))
        y += self._text(f"step {t}    budget left {budget} / {b0}", (x, y)) + 3
        bar = pygame.Rect(x, y, PANEL_W - 28, 8)
        pygame.draw.rect(s, (70, 72, 84), bar)
        pygame.draw.rect(s, COLORS["good"], pygame.Rect(x, y, round(bar.w * budget / b0), 8))
        y += 14
        ret = float(_np(state.episode_return))
        max_av = p.reward_scale * (1.0 - p.reference_min_entropy) * b0
        y += self._text(f"step reward {reward:6.2f}  (max {p.reward_scale:g})", (x, y)) + 2
        y += self._text(f"return so far {ret:8.1f}", (x, y)) + 2
        y += self._text(f"max available {max_av:8.1f}  ({100 * ret / max_av:5.1f}% so far)",
                        (x, y)) + 2
        known = self._known(state)
        m = int(_np(state.num_targets))
        world = []
        if p.solid_targets:
            world.append("solid targets")
        if not p.known_targets:
            world.append(f"targets found {int(known[:m].sum())} / {m}")
        if world:
            y += self._text("   ".join(world), (x, y), self._small, COLORS["dim"]) + 2
        y += 6

        # per-target table
        m = int(_np(state.num_targets))
        count = _np(state.obs_count).astype(float)
        ent_sum = _np(state.entropy_sum).astype(float)
        hbar = np.where(count > 0, ent_sum / np.maximum(count, 1), 1.0)
        conf = _np(info.get("confidence", np.zeros(p.max_targets))).astype(float)
        in_view = _np(info.get("in_view", np.zeros(p.max_targets, bool))).astype(bool)
        tcls = _np(state.target_class)
        cols = (0, 26, 150, 225, 300)
        for cx, head in zip(cols, ("#", "class", "conf", "mean H", "obs"), strict=True):
            self._text(head, (x + cx, y), self._small, COLORS["dim"])
        y += 16
        for i in range(m):
            c = int(tcls[i])
            color = (icons.IN_VIEW if in_view[i] else COLORS["text"] if known[i]
                     else COLORS["dim"])
            pygame.draw.rect(s, icons.class_color(c), pygame.Rect(x + 12, y + 3, 9, 9))
            self._text(str(i), (x + cols[0], y), self._small, color)
            self._text(p.class_names[c][:16], (x + cols[1], y), self._small, color)
            self._text(f"{conf[i]:.2f}" if in_view[i] else "-", (x + cols[2], y), self._small,
                       color)
            self._text(f"{hbar[i]:.3f}", (x + cols[3], y), self._small, color)
            self._text(f"{int(count[i])}", (x + cols[4], y), self._small, color)
            y += 17
        y += 6
        self._draw_histograms(state, y, m)

    def _draw_histograms(self, state, y: int, m: int) -> None:
        """Fig. 4.3: each target's mean confidence per class, prob_sum / obs_count."""
        p, s = self.params, self.surface
        x = self._panel_x + 14
        w = PANEL_W - 28
        self._text("mean confidence per class (fig. 4.3)", (x, y), self._small, COLORS["dim"])
        y += 16
        if m == 0:
            return
        prob = _np(state.prob_sum).astype(float)
        count = _np(state.obs_count).astype(float)
        tcls = _np(state.target_class)
        n = p.num_classes
        avail = HEIGHT - y - 22  # room for the class labels at the bottom
        h = min(90, avail // m)
        chart_h = h - 16
        slot = w / n
        for i in range(m):
            top = y + 14
            seen = count[i] > 0
            mean = prob[i] / count[i] if seen else np.zeros(n)
            label = f"target {i}: {p.class_names[int(tcls[i])]}"
            if seen:
                guess = int(np.argmax(mean))
                ok = "right" if guess == int(tcls[i]) else "WRONG"
                label += f"   best guess {p.class_names[guess]} ({ok})"
            else:
                label += "   not seen yet"
            self._text(label, (x, y), self._small)
            frame = pygame.Rect(x, top, w, chart_h)
            pygame.draw.rect(s, (52, 54, 64), frame)
            pygame.draw.line(s, (80, 82, 94), (x, top + chart_h // 2), (x + w, top + chart_h // 2))
            img = self._tiny.render("1", True, COLORS["dim"])
            s.blit(img, img.get_rect(topright=(x - 2, top)))
            for c in range(n):
                bh = round(chart_h * float(np.clip(mean[c], 0, 1)))
                col = icons.class_color(c) if c == int(tcls[i]) else COLORS["bar"]
                bx = x + round(c * slot) + 2
                pygame.draw.rect(s, col, pygame.Rect(bx, top + chart_h - bh,
                                                     max(1, round(slot) - 4), bh))
            y += h
        for c in range(n):  # class labels once, under the last chart
            img = self._tiny.render(_short(p.class_names[c]), True, COLORS["dim"])
            cx = x + round((c + 0.5) * slot)
            s.blit(img, img.get_rect(midtop=(cx, y + 1)))

    def _camera_images(self, state):
        """``(T, H, W)`` camera images of every slot and, with a learned detector,
        its ``(T, N)`` probabilities on them. A draw of the camera seeded by the
        step number (the renderer does not see the step's uniforms), so it shows
        what the camera sees, not the very image the step's detector classified."""
        if self._camera_fn is None:
            import jax

            from reload.sim import camera, core, registry
            from reload.sim.learned import LearnedDetector

            p = self.params
            det = registry.detector_of(p)
            learned = det if isinstance(det, LearnedDetector) else None

            def fn(st):
                key = jax.random.fold_in(jax.random.PRNGKey(0), st.time)
                u = core.bits_to_uniform(jax.random.bits(
                    key, (p.max_targets * camera.DRAWS_PER_IMAGE,), np.uint32))
                g = core.geometry(st, p)
                imgs = camera.render_slots(u, st.target_class, g.distance, g.alpha,
                                           p.target_radius)
                probs = learned.weights(p).probabilities(imgs) if learned else None
                return imgs, probs

            self._camera_fn = jax.jit(fn)
        imgs, probs = self._camera_fn(state)
        return np.asarray(imgs), None if probs is None else np.asarray(probs)

    def _first_person(self, state) -> np.ndarray:
        """The first-person frame of ``state`` with its boxes drawn, (FIRST_PERSON,
        FIRST_PERSON, 3) uint8. Its look (clutter, light, noise) is drawn from a key of
        the episode's budget, so it stays steady within an episode."""
        from reload.render.detections import draw_detections, true_detections

        if self._frame_fn is None:
            import jax

            from reload.sim import frames

            p = self.params

            def fn(st):
                key = jax.random.fold_in(jax.random.PRNGKey(0), st.initial_budget)
                return frames.render_frame(key, st, p)

            self._frame_fn = jax.jit(fn)
        st = type(state)(*[None if x is None else np.asarray(x) for x in state])
        frame = self._frame_fn(st)
        if self.detections is None:
            boxes, labels, scores = true_detections(frame, _np(state.target_class))
        else:
            boxes, labels, scores = self.detections(frame, state)
        return draw_detections(frame.rgb, boxes, labels, scores, size=FIRST_PERSON,
                               class_names=self.params.class_names, font_px=17)

    def _draw_camera(self, state, info: dict) -> None:
        """The camera column: the first-person frame with its boxes, then each
        target's camera image (two a row, the ones in view first), with the learned
        detector's top class on it when ``detector="learned"``."""
        p, s = self.params, self.surface
        x0 = WORLD_PX
        pygame.draw.rect(s, (20, 20, 26), pygame.Rect(x0, 0, CAMERA_W, HEIGHT))
        what = "true boxes, visible share" if self.detections is None else "detections"
        self._text(f"first-person camera ({what})", (x0 + 10, 8), self._small)
        fp = self._first_person(state)
        s.blit(pygame.surfarray.make_surface(fp.transpose(1, 0, 2)),
               (x0 + (CAMERA_W - FIRST_PERSON) // 2, 28))
        top = 28 + FIRST_PERSON + 10
        self._text("each target, centred", (x0 + 10, top), self._small)
        imgs, probs = self._camera_images(state)
        m = int(_np(state.num_targets))
        in_view = _np(info.get("in_view", np.zeros(p.max_targets, bool))).astype(bool)
        order = sorted(range(m), key=lambda i: (not in_view[i], i))
        tile, gap = CAMERA_TILE, (CAMERA_W - 2 * CAMERA_TILE) // 3
        for n, i in enumerate(order):
            x = x0 + gap + (n % 2) * (tile + gap)
            y = top + 22 + (n // 2) * (tile + 22)
            if y + tile + 20 > HEIGHT:
                break
            self._camera_tile(state, i, imgs[i], None if probs is None else probs[i],
                              bool(in_view[i]), (x, y))

    def _camera_tile(self, state, i: int, img, probs, in_view: bool, at) -> None:
        """One target's camera image at ``at`` with its caption."""
        p, s, tile = self.params, self.surface, CAMERA_TILE
        x, y = at
        grey = (np.clip(img, 0, 1) * 255).astype(np.uint8)
        if not in_view:
            grey = (grey // 3 + 20).astype(np.uint8)  # dimmed: not seen this step
        rgb = np.repeat(grey.T[:, :, None], 3, axis=2)  # surfarray is (W, H)
        surf = pygame.transform.scale(pygame.surfarray.make_surface(rgb), (tile, tile))
        s.blit(surf, (x, y))
        pygame.draw.rect(s, icons.IN_VIEW if in_view else (70, 70, 80),
                         pygame.Rect(x - 2, y - 2, tile + 4, tile + 4), 2)
        c = int(_np(state.target_class)[i])
        label = f"#{i} {p.class_names[c][:12]}"
        if probs is not None and in_view:
            top = int(probs.argmax())
            label = f"#{i} sees {p.class_names[top][:9]} {probs[top]:.2f}"
        elif not in_view:
            label = f"#{i} out of view"
        self._text(label, (x - 4, y + tile + 3), self._tiny,
                   COLORS["text"] if in_view else COLORS["dim"])

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._window is not None:
            pygame.display.quit()
            self._window = None
