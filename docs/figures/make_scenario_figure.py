"""docs/figures/scenario-cluttered-room.png: the hand-crafted policy 60 steps into the
cluttered-room scenario with solid and unknown targets (docs/scenarios.md).

    SDL_VIDEODRIVER=dummy PYTHONPATH=src python docs/figures/make_scenario_figure.py
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import imageio.v3 as iio  # noqa: E402
import jax  # noqa: E402

from reload.policies import get_policy  # noqa: E402
from reload.render.renderer import SimRenderer  # noqa: E402
from reload.sim import core  # noqa: E402
from reload.sim.scenarios import scenario_params  # noqa: E402

STEPS = 60


def main() -> None:
    p = scenario_params("cluttered-room", solid_targets=True, known_targets=False)
    pol = get_policy("handcrafted")
    obs, s = core.reset(jax.random.PRNGKey(0), p)
    carry = pol.init(p)
    act = jax.jit(lambda o, c, st: pol.act(None, o, c, st, p))
    step = jax.jit(lambda k, st, a: core.step(k, st, a, p))
    trail, info, r = [tuple(map(float, s.robot_pos))], {}, 0.0
    for t in range(STEPS):
        a, carry = act(obs, carry, s)
        obs, s, r, _, info = step(jax.random.PRNGKey(t), s, a)
        trail.append(tuple(map(float, s.robot_pos)))
    rd = SimRenderer(p, mode="rgb_array")
    rd.title = f"handcrafted, cluttered-room, solid + unknown targets, step {STEPS}"
    frame = rd.draw(s, info=info, reward=float(r), trail=trail)
    rd.close()
    out = Path(__file__).with_name("scenario-cluttered-room.png")
    iio.imwrite(out, frame)
    print(out)


if __name__ == "__main__":
    main()
