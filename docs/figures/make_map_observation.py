"""docs/figures/map_observation.png: three states, each as the world (left) and the
channels of its egocentric map image (docs/map-observation.md).

    PYTHONPATH=src python docs/figures/make_map_observation.py [OUT.png]

Row 1: no walls; target 0 straight ahead (it must appear above the image's centre),
target 1 to the robot's right (right of the centre), target 2 behind on the left;
the robot has looked at target 0 for 6 steps (lower entropy, some counts).
Row 2: two walls; the one ahead cuts the FOV cone. Row 3: a random world with 4
walls and up to 10 targets (reset seed 7).
"""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp

from reload.render.map_view import fig_map_channels
from reload.sim import core
from reload.sim.params import SimParams


def main(out: str = "docs/figures/map_observation.png") -> None:
    # the image is drawn from the state's own walls, so one params serves all rows
    p = SimParams(observation="map+counts", num_walls=4, max_targets=10)
    step = jax.jit(core.step)
    s1 = core.make_state(p, robot_pos=[250.0, 150.0], robot_heading=90.0,
                         target_pos=[[250.0, 320.0], [420.0, 150.0], [120.0, 60.0]])
    for _ in range(6):
        _, s1, *_ = step(jax.random.PRNGKey(0), s1, jnp.zeros(2), p)
    s2 = core.make_state(p, robot_pos=[150.0, 120.0], robot_heading=60.0,
                         target_pos=[[250.0, 300.0], [420.0, 100.0], [80.0, 400.0]],
                         walls=[[180.0, 330.0, 380.0, 400.0], [300.0, 150.0, 360.0, 260.0]])
    _, s3 = core.reset(jax.random.PRNGKey(7), p)
    print(fig_map_channels([s1, s2, s3], p, out))


if __name__ == "__main__":
    main(*sys.argv[1:])
