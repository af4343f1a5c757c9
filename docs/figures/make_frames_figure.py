"""The first-person camera frames' figures (docs/frames.md).

    SDL_VIDEODRIVER=dummy PYTHONPATH=src python docs/figures/make_frames_figure.py [--out DIR]

Writes:

- ``frames.png``: 12 first-person frames (64 x 64, :func:`reload.sim.frames.render_frame`)
  with their true boxes and visible fractions drawn
  (:func:`reload.render.detections.draw_detections`): two rows of random worlds
  (seeds 0-7, half of them with 3 walls), the robot turned to face target 0 with a
  random offset, and a row of one tv-monitor seen from the front, a side, the back
  and partly behind a cat;
- ``frames_view.png``: ``reload record --camera``'s frame of the first of those worlds
  (the top-down view, the first-person frame with its boxes, the per-target images).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import imageio.v2 as imageio
import jax
import numpy as np

from reload.render.detections import draw_detections, true_detections
from reload.render.renderer import SimRenderer
from reload.sim import core, frames
from reload.sim.params import SimParams

TILE = 192


def facing_world(seed: int, params: SimParams):
    """A random world (reset with ``seed``) with the robot turned towards target 0,
    give or take half the field of view."""
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    _, st = core.reset(k1, params)
    d = np.asarray(st.target_pos[0] - st.robot_pos)
    off = float(jax.random.uniform(k2, minval=-0.5, maxval=0.5)) * params.fov
    return st._replace(robot_heading=np.float32((math.degrees(math.atan2(d[1], d[0])) + off)
                                                % 360.0))


def posed(params: SimParams):
    """A tv-monitor 150 units ahead seen from its front, a side and its back, and
    (the fourth) a cat in front of it hiding part of it."""
    out = []
    for heading in (180.0, 90.0, 0.0):
        out.append(core.make_state(params, robot_pos=(100.0, 250.0), robot_heading=0.0,
                                   target_pos=[(250.0, 250.0)], target_heading=[heading],
                                   target_class=[6]))
    out.append(core.make_state(params, robot_pos=(100.0, 250.0), robot_heading=0.0,
                               target_pos=[(300.0, 250.0), (190.0, 268.0)],
                               target_heading=[180.0, 200.0], target_class=[6, 2]))
    return out


def tile(state, params: SimParams, key) -> np.ndarray:
    fr = jax.jit(lambda k, s: frames.render_frame(k, s, params))(key, state)
    boxes, labels, scores = true_detections(fr, np.asarray(state.target_class))
    return draw_detections(fr.rgb, boxes, labels, scores, class_names=params.class_names,
                           size=TILE, font_px=15)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/figures")
    out = Path(ap.parse_args().out)
    tiles = []
    for seed in range(8):
        p = SimParams(num_walls=3 if seed % 2 else 0)
        tiles.append(tile(facing_world(seed, p), p, jax.random.PRNGKey(100 + seed)))
    p = SimParams()
    tiles += [tile(st, p, jax.random.PRNGKey(200 + i)) for i, st in enumerate(posed(p))]
    pad = np.full((TILE, 4, 3), 255, np.uint8)
    rows = [np.concatenate(sum(([t, pad] for t in tiles[r * 4:(r + 1) * 4]), [])[:-1], axis=1)
            for r in range(3)]
    hpad = np.full((4, rows[0].shape[1], 3), 255, np.uint8)
    imageio.imwrite(out / "frames.png", np.concatenate([rows[0], hpad, rows[1], hpad, rows[2]]))
    p = SimParams()
    st = facing_world(0, p)
    r = SimRenderer(p, mode="rgb_array", camera=True)
    info = {"in_view": np.asarray(core.geometry(st, p).in_fov)}
    imageio.imwrite(out / "frames_view.png", r.draw(st, info=info))
    r.close()
    print(f"wrote {out / 'frames.png'} and {out / 'frames_view.png'}")


if __name__ == "__main__":
    main()
