"""The fuzz campaign's checker (benchmarks/fuzz.py, issue 17): a short run finds
no anomaly, and the checker flags injected ones."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from reload.sim.params import SimParams

_spec = importlib.util.spec_from_file_location(
    "reload_fuzz", Path(__file__).parents[1] / "benchmarks" / "fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)


def test_short_fuzz_run_finds_no_anomaly():
    for over in ({}, {"action": "discrete", "num_walls": 2, "observation": "absolute"}):
        n, counts = fuzz.fuzz_one(SimParams(**over), 4000, seed=0, batch=64, chunk=32)
        assert n >= 4000
        assert counts.sum() == 0, dict(zip(fuzz.KINDS, counts, strict=True))


def test_checker_flags_injected_anomalies():
    p = SimParams()
    low, high = fuzz.bounds(p)
    n, t = 8, p.max_targets
    obs = jnp.asarray(np.clip(np.zeros((n, p.obs_size), np.float32), low, high))
    ok = dict(obs=obs, reward=jnp.ones(n), budget=jnp.ones(n, jnp.int32),
              hbar=jnp.full((n, t), 0.5), robot_pos=jnp.full((n, 2), 100.0))

    def counts(**bad):
        c = fuzz.check(**{**ok, **bad}, p=p, low=low, high=high)
        return dict(zip(fuzz.KINDS, np.asarray(c).tolist(), strict=True))

    assert sum(counts().values()) == 0
    assert counts(obs=obs.at[3, 4].set(jnp.nan))["obs_nonfinite"] == 1
    assert counts(obs=obs.at[2, 0].set(-1.0))["obs_out_of_space"] == 1  # budget -1
    assert counts(reward=ok["reward"].at[0].set(jnp.inf))["reward_nonfinite"] == 1
    assert counts(reward=ok["reward"].at[1].set(p.reward_scale * 2))["reward_out_of_range"] == 1
    assert counts(budget=ok["budget"].at[5].set(-1))["budget_negative"] == 1
    assert counts(hbar=ok["hbar"].at[6, 0].set(1.5))["entropy_out_of_range"] == 1
    assert counts(hbar=ok["hbar"].at[6, 0].set(jnp.nan))["entropy_out_of_range"] == 1
    assert counts(robot_pos=ok["robot_pos"].at[7, 1].set(p.hi + 1))["robot_outside"] == 1
