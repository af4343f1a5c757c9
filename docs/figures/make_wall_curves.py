"""docs/figures/training_wall_time.png: training evaluation (% of max available)
against wall time for the runs of docs/training.md ("Learned policies over target sets").

    python docs/figures/make_wall_curves.py LABEL=RUN_DIR ... [--mlp LABEL=RUN_DIR:SECONDS:STEPS]

Each RUN_DIR's curves.csv must have wall_s. ``--mlp`` adds a run written before
curves.csv recorded wall time (the 0.2 PPO-MLP run): its wall time is interpolated
linearly from its total (SECONDS for STEPS steps per seed), and the label says so.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import numpy as np
import pandas as pd

from reload.render.figures import fig_return_vs_wall_time
from reload.sim import SimParams, core
from reload.train.run import EVAL_SEED


def eval_max_available(episodes: int = 128) -> float:
    """Mean max available over the training evaluation's episodes."""
    p = SimParams()
    keys = jax.random.split(jax.random.PRNGKey(EVAL_SEED), episodes)
    _, _, st = jax.vmap(lambda k: core.reset_stream(k, p))(keys)
    return float(np.mean(np.asarray(core.max_available(st.initial_budget, p))))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--mlp", action="append", default=[])
    ap.add_argument("--out", default=str(Path(__file__).with_name("training_wall_time")))
    ap.add_argument("--budget-s", type=float, default=1800.0)
    a = ap.parse_args()
    runs = {}
    for item in a.runs:
        label, d = item.split("=", 1)
        runs[label] = pd.read_csv(Path(d) / "curves.csv")
    for item in a.mlp:
        label, rest = item.split("=", 1)
        d, seconds, steps = rest.rsplit(":", 2)
        df = pd.read_csv(Path(d) / "curves.csv")
        df = df[df["step"] <= int(steps)].copy()
        df["wall_s"] = df["step"] * float(seconds) / int(steps)
        runs[f"{label} (wall time interpolated)"] = df
    mx = eval_max_available()
    print(f"training evaluation max available: {mx:.1f}")
    for label, df in runs.items():
        g = df.groupby("step").agg(ret=("eval_return", "mean"), wall=("wall_s", "max"))
        within = g[g["wall"] <= a.budget_s]
        print(f"{label}: best mean evaluation within {a.budget_s:.0f} s: "
              f"{within['ret'].max():.1f} ({100 * within['ret'].max() / mx:.2f}%)")
    print(fig_return_vs_wall_time(runs, a.out, max_available=mx, budget_s=a.budget_s))


if __name__ == "__main__":
    main()
