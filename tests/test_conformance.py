"""Conformance with the thesis's own simulator.

``data/original-trajectories.json`` was recorded from the thesis's published
SimpleSim code (see ``data/original-trajectories.README.md``): 60 episodes of
random, extreme (+-1) and hand-crafted twists. Our core replays every action
from the same world and must reproduce every pose, every in-view flag and every
noise-free true-class confidence within float32 tolerance.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reload  # noqa: F401
from reload.sim import core
from reload.sim.params import SimParams

DATA = Path(__file__).parent / "data" / "original-trajectories.json"
POSE_TOL = 1e-3  # units and degrees: float32 over up to 120 steps (worst measured 3.5e-4)
CONF_TOL = 1e-5


def _load():
    with open(DATA) as f:
        return json.load(f)


def _params(rec) -> SimParams:
    return SimParams(fov=float(rec["fov_deg"]), linear_step=float(rec["linear_step"]),
                     angular_step=float(rec["angular_step"]), world_size=float(rec["world"]),
                     noise_std=0.0)


@jax.jit
def _geometry_conf(state):
    g = core.geometry(state, PARAMS)
    return g.in_fov, core.true_class_confidence(g.distance, g.alpha, PARAMS)


REC = _load()
PARAMS = _params(REC)
_move = jax.jit(lambda s, a: core.move(s, a, PARAMS))


def replay(ep):
    """Our poses, flags and confidences along one recorded episode."""
    w = ep["world"]
    m = w["num_targets"]
    tg = np.asarray(w["targets"], np.float64)[:m]
    s = core.make_state(PARAMS, robot_pos=w["robot"][:2], robot_heading=w["robot"][2],
                        target_pos=tg[:, :2], target_heading=tg[:, 2],
                        target_class=tg[:, 3].astype(int), budget=w["budget"])
    poses, flags, confs = [], [], []
    for st in ep["steps"]:
        s = _move(s, jnp.asarray(st["action"], jnp.float32))
        in_fov, conf = _geometry_conf(s)
        poses.append([float(s.robot_pos[0]), float(s.robot_pos[1]), float(s.robot_heading)])
        flags.append(np.asarray(in_fov)[:m].tolist())
        confs.append(np.asarray(conf)[:m].tolist())
    return np.asarray(poses), flags, np.asarray(confs)


def _heading_err(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


def test_the_recorded_data_covers_every_policy_and_target_count():
    eps = REC["episodes"]
    assert len(eps) == 60 and sum(len(e["steps"]) for e in eps) == 5646
    assert {e["policy"] for e in eps} == {"random", "extreme", "naive"}
    assert {e["world"]["num_targets"] for e in eps} == {1, 2, 3, 4, 5}


@pytest.mark.parametrize("i", range(len(REC["episodes"])))
def test_replay_matches_the_original(i):
    ep = REC["episodes"][i]
    poses, flags, confs = replay(ep)
    want = np.asarray([st["robot"] for st in ep["steps"]])
    np.testing.assert_allclose(poses[:, :2], want[:, :2], atol=POSE_TOL, rtol=0)
    assert _heading_err(poses[:, 2], want[:, 2]).max() <= POSE_TOL
    want_flags = [st["in_view"] for st in ep["steps"]]
    bad = [(k, a, b) for k, (a, b) in enumerate(zip(flags, want_flags, strict=True)) if a != b]
    assert not bad, f"in-view flags differ at steps {bad[:5]}"
    want_conf = np.asarray([st["true_confidence"] for st in ep["steps"]])
    np.testing.assert_allclose(confs, want_conf, atol=CONF_TOL, rtol=0)


def test_the_old_turn_first_order_would_fail_the_replay():
    """The check has teeth: the pre-0.2 order (turn, then drive along the new
    heading) misses the recorded poses by units, not by float32 noise."""
    ep = next(e for e in REC["episodes"] if e["policy"] == "extreme")
    x, y, h = ep["world"]["robot"]
    worst = 0.0
    for st in ep["steps"]:
        v, w = st["action"]
        h = h + 20.0 * w
        x = min(max(x + 20.0 * v * math.cos(math.radians(h)), 25.0), 475.0)
        y = min(max(y + 20.0 * v * math.sin(math.radians(h)), 25.0), 475.0)
        worst = max(worst, math.hypot(x - st["robot"][0], y - st["robot"][1]))
    assert worst > 1.0
