"""Planner and oracle against the baselines (issue 7): scores and evaluation time.

    PYTHONPATH=src python benchmarks/bench_planner.py [--episodes 1000] [--seed 0]
        [--policies random,handcrafted,planner,oracle] [--markdown FILE]

For each policy: mean and standard deviation of the return, a 95% bootstrap
confidence interval of the mean (10,000 resamples, fixed seed), % of max
available (mean return / mean max available), the same % per number of
targets M, and the wall time of ``evaluate(policy, episodes, seed)`` including
compilation (target: <= 120 s for 1000 episodes on the 2-core machine). All
policies see the same episodes (the harness's common random numbers).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

import reload  # noqa: F401
from reload.evaluate.harness import evaluate


def bootstrap_ci(x: np.ndarray, n: int = 10_000, seed: int = 0) -> tuple[float, float]:
    # a plain percentile bootstrap of the mean; scipy is not a dependency
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(n, len(x)))
    means = x[idx].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def summarise(res, wall: float) -> dict:
    ret, mx = res.episode_return, res.max_available
    per_m = {}
    for m in range(1, res.params.max_targets + 1):
        sel = res.num_targets == m
        per_m[m] = float(ret[sel].mean() / mx[sel].mean() * 100) if sel.any() else float("nan")
    lo, hi = bootstrap_ci(ret)
    return {"policy": res.policy, "mean": float(ret.mean()), "std": float(ret.std()),
            "ci": (lo, hi), "pct": float(ret.mean() / mx.mean() * 100), "per_m": per_m,
            "wall": wall}


def markdown(rows: list[dict], episodes: int, seed: int) -> str:
    ms = sorted(rows[0]["per_m"])
    head = ("| policy | mean return +- std | 95% CI of the mean | % of max available | "
            + " | ".join(f"M={m}" for m in ms) + " | eval time |")
    sep = "|" + " --- |" * (5 + len(ms))
    lines = [f"{episodes} episodes, seed {seed} (same episodes for every policy).", "",
             head, sep]
    for r in rows:
        per = " | ".join(f"{r['per_m'][m]:.1f}%" for m in ms)
        lines.append(f"| {r['policy']} | {r['mean']:.1f} +- {r['std']:.1f} | "
                     f"[{r['ci'][0]:.1f}, {r['ci'][1]:.1f}] | {r['pct']:.2f}% | {per} | "
                     f"{r['wall']:.1f} s |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policies", default="random,handcrafted,planner,oracle")
    ap.add_argument("--markdown", default=None, help="also write the table to this file")
    args = ap.parse_args()
    rows = []
    for name in args.policies.split(","):
        t = time.perf_counter()
        res = evaluate(name, args.episodes, seed=args.seed)
        wall = time.perf_counter() - t
        r = summarise(res, wall)
        rows.append(r)
        per = " ".join(f"M{m}={v:.1f}%" for m, v in r["per_m"].items())
        print(f"{name:12s} {r['mean']:8.1f} +- {r['std']:7.1f}  CI [{r['ci'][0]:.1f}, "
              f"{r['ci'][1]:.1f}]  {r['pct']:6.2f}% of max  {per}  eval {wall:.1f} s",
              flush=True)
    table = markdown(rows, args.episodes, args.seed)
    print()
    print(table)
    if args.markdown:
        d = os.path.dirname(os.path.abspath(args.markdown))
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(table)
        os.replace(tmp, args.markdown)


if __name__ == "__main__":
    main()
