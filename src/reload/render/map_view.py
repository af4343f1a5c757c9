"""Pictures of the map observation (:mod:`reload.sim.map_obs`): the world as the
renderer's top-down view would show it, beside each channel of the robot's
egocentric image, so that the image can be checked by eye (a target ahead of the
robot must appear above the image's centre, one to its right on the right).

    from reload.render.map_view import fig_map_channels
    fig_map_channels([state_a, state_b], params, "map.png")
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reload.fileio import atomic_write
from reload.sim import core
from reload.sim.map_obs import is_map
from reload.sim.observations import observation_format
from reload.sim.params import SimParams


def _world_panel(ax, state: core.SimState, params: SimParams) -> None:
    from matplotlib.patches import Circle, Rectangle, Wedge

    w = params.world_size
    ax.add_patch(Rectangle((0, 0), w, w, fill=False, lw=1.5, color="k"))
    for x0, y0, x1, y1 in np.asarray(state.walls):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.35"))
    x, y = (float(v) for v in np.asarray(state.robot_pos))
    h = float(state.robot_heading)
    ax.add_patch(Wedge((x, y), 1.5 * w, h - params.fov / 2, h + params.fov / 2,
                       color="gold", alpha=0.35))
    hbar = np.asarray(core.mean_entropy(state))
    for m in range(int(state.num_targets)):
        tx, ty = (float(v) for v in np.asarray(state.target_pos[m]))
        ax.add_patch(Circle((tx, ty), params.target_radius, color=(0.2, 0.4, 0.9)))
        ax.text(tx, ty, f"{m}\nH={hbar[m]:.2f}", ha="center", va="center", fontsize=6,
                color="w")
    ax.add_patch(Circle((x, y), params.robot_radius, color="crimson"))
    r = math.radians(h)
    ax.arrow(x, y, 60 * math.cos(r), 60 * math.sin(r), width=6, color="k")
    pad = 0.1 * w
    ax.set_xlim(-pad, w + pad)
    ax.set_ylim(-pad, w + pad)
    ax.set_aspect("equal")
    ax.set_title(f"world (heading {h:.0f} deg)", fontsize=8)
    ax.tick_params(labelsize=6)


def fig_map_channels(states: Sequence[core.SimState], params: SimParams,
                     out: str | os.PathLike) -> Path:
    """One row per state: the world, then every channel of its map image (the
    robot at the centre, facing up). ``params.observation`` must be a map format."""
    from matplotlib.figure import Figure

    fmt = observation_format(params)
    if not is_map(fmt):
        raise ValueError(f"fig_map_channels: params.observation={params.observation!r} is "
                         "not a map observation ('map' or 'map+counts')")
    n, c = len(states), len(fmt.channels)
    fig = Figure(figsize=(2.2 * (c + 1), 2.3 * n), layout="constrained")
    axes = fig.subplots(n, c + 1, squeeze=False)
    for i, s in enumerate(states):
        _world_panel(axes[i, 0], s, params)
        img = np.asarray(fmt.image(core.observe(s, params), params))
        p = img.shape[0]
        for j, name in enumerate(fmt.channels):
            ax = axes[i, j + 1]
            ax.imshow(img[..., j], cmap="gray", vmin=0.0, vmax=1.0, interpolation="nearest")
            ax.plot([p / 2 - 0.5], [p / 2 - 0.5], marker="^", color="crimson", ms=5)
            ax.set_title(name, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, lambda tmp: fig.savefig(tmp, format="png", dpi=110), suffix=".png")
    return out
