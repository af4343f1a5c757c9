"""The cheap edge values of SimParams's documented ranges each complete a short
evaluation with finite returns and episodes inside their ranges (all of them, with
timings, in benchmarks/bench_edges.py and docs/reliability.md; no time is asserted)."""

from __future__ import annotations

import numpy as np
import pytest

from reload.evaluate import run_evaluation

CHEAP_EDGES = [
    ["max_targets=64", "min_targets=64"],
    ["num_classes=1000"],
    ["world_size=1e6"],
    ["fov=0.001"],
    ["fov=179.999"],
    ["max_budget=1"],
    ["linear_step=500", "angular_step=180", "noise_std=10", "under_robot_eps=24.999"],
    ["action=discrete", "discrete_move=500", "discrete_turn=180", "reward_scale=1e6"],
    ["num_walls=64", "max_budget=20"],
]


@pytest.mark.parametrize("options", CHEAP_EDGES, ids=lambda o: " ".join(o))
def test_an_edge_value_completes_a_short_evaluation(options):
    out = run_evaluation(["random"], episodes=2, seed=0, env_options=options)
    r = out["random"].results
    p = r.params
    assert np.all(np.isfinite(r.episode_return)) and np.all(r.episode_return >= 0)
    assert np.all(r.episode_return <= p.reward_scale * r.budget)
    assert np.all((r.num_targets >= p.min_targets) & (r.num_targets <= p.max_targets))
    assert np.all((r.budget >= p.min_budget) & (r.budget <= p.max_budget))
    assert np.all(r.obs_count.sum(axis=1) <= r.budget * r.num_targets)
