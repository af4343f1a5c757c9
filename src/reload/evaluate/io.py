"""Saving and loading evaluation results, atomically.

A directory ``D`` of one policy's results holds ``episodes.csv`` (one row per
episode: policy, seed (of the run; episode ``e`` is drawn from
``fold_in(PRNGKey(seed), e)``), episode, num_targets, budget, return,
max_available, obs_count_i (the steps target i was in view, which are also its
observations: the simulated detector observes every target in view once per
step), final_entropy_i), ``summary.json`` (every metric, the seed, the
env params and versions) and, if paths were recorded, ``paths.npz``. Every file
is written to a temporary name in the same directory and renamed into place,
so a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reload import provenance
from reload.evaluate.harness import EpisodeResults
from reload.fileio import atomic_write, atomic_write_json
from reload.sim.params import SimParams


def input_files(params: SimParams) -> dict[str, str]:
    """sha256 of each file the environment ``params`` reads (its scenario files and
    its detector's weights), by resolved path: what a result file records so that an
    edited file is told apart."""
    from reload.sim.inputs import world_files

    return provenance.input_hashes(world_files(params))


def to_frame(r: EpisodeResults) -> pd.DataFrame:
    """One row per episode, in the shared ``episodes.csv`` format."""
    cols: dict[str, Any] = {
        "policy": r.policy,
        "seed": r.seed,
        "episode": r.episode,
        "num_targets": r.num_targets,
        "budget": r.budget,
        "return": r.episode_return,
        "max_available": r.max_available,
    }
    for i in range(r.obs_count.shape[1]):
        cols[f"obs_count_{i}"] = r.obs_count[:, i]
    for i in range(r.final_entropy.shape[1]):
        cols[f"final_entropy_{i}"] = r.final_entropy[:, i]
    return pd.DataFrame(cols)


def save_results(r: EpisodeResults, out_dir: str | os.PathLike,
                 summary: dict | None = None) -> Path:
    """Write ``episodes.csv``, ``summary.json`` (and ``paths.npz``) into ``out_dir``."""
    from reload.evaluate.metrics import summarize

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df = to_frame(r)
    atomic_write(out / "episodes.csv", lambda tmp: df.to_csv(tmp, index=False, float_format="%.6g"))
    if r.paths is not None:
        def write_npz(tmp):
            with open(tmp, "wb") as f:
                np.savez_compressed(f, paths=r.paths, targets=r.targets,
                                    num_targets=r.num_targets[: len(r.paths)],
                                    budget=r.budget[: len(r.paths)])
        atomic_write(out / "paths.npz", write_npz)
    summary = summary if summary is not None else summarize(r)
    meta = {"params": r.params.to_dict(), "versions": provenance.versions(),
            **provenance.simulator(), "num_episodes": r.num_episodes,
            "inputs": input_files(r.params)}
    atomic_write_json(out / "summary.json", {**summary, **meta})
    return out


def load_results(in_dir: str | os.PathLike) -> EpisodeResults:
    """Read back what :func:`save_results` wrote."""
    d = Path(in_dir)
    csv, js = d / "episodes.csv", d / "summary.json"
    for f in (csv, js):
        if not f.is_file():
            raise FileNotFoundError(f"load_results: {f} is missing (not an evaluation directory)")
    meta = json.loads(js.read_text())
    params = SimParams.from_dict(meta["params"])
    df = pd.read_csv(csv)
    t = params.max_targets
    paths = targets = None
    if (d / "paths.npz").is_file():
        with np.load(d / "paths.npz") as z:
            paths, targets = z["paths"], z["targets"]
    return EpisodeResults(
        policy=str(df["policy"].iloc[0]), seed=int(meta.get("seed", 0)), params=params,
        episode=df["episode"].to_numpy(), num_targets=df["num_targets"].to_numpy(),
        budget=df["budget"].to_numpy(), episode_return=df["return"].to_numpy(np.float64),
        max_available=df["max_available"].to_numpy(np.float64),
        obs_count=df[[f"obs_count_{i}" for i in range(t)]].to_numpy(),
        final_entropy=df[[f"final_entropy_{i}" for i in range(t)]].to_numpy(np.float32),
        paths=paths, targets=targets,
    )
