"""% of max available of policies over map images and over vectors, side by side
(docs/map-observation.md).

    PYTHONPATH=src python benchmarks/map_vs_vector.py --walls 0 --episodes 200 \\
        cnn=RUN_DIR/best.ckpt set=RUN_DIR/best.ckpt [handcrafted] [--by-m 50]

Each policy is evaluated by the harness (reload.evaluate, seed 0, so every policy
meets the same worlds) in worlds of up to 10 targets (M uniform in 1..10, as the
thesis draws it) with ``--walls`` walls; ``--by-m K`` adds K episodes with exactly
M targets for each M = 1..10. Prints markdown tables: % of max (95% bootstrap CI), mean return, and
the seconds each evaluation took.
"""

from __future__ import annotations

import argparse
import time

from reload.evaluate import evaluate
from reload.evaluate.metrics import return_stats
from reload.policies import get_policy
from reload.sim.params import SimParams


def row(name: str, r, seconds: float) -> str:
    s = return_stats(r.episode_return, r.max_available)
    lo, hi = s["pct_max_ci95"]
    return (f"| {name} | {s['pct_max']:.1f} [{lo:.1f}, {hi:.1f}] | {s['mean']:.1f} | "
            f"{s['episodes']} | {seconds:.0f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+", help="NAME=CHECKPOINT or a built-in policy name")
    ap.add_argument("--walls", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--by-m", type=int, default=0, help="episodes at each M = 1..10")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    pols = []
    for spec in args.policies:
        name, _, path = spec.partition("=")
        pols.append((name, get_policy(path or name)))
    base = SimParams(max_targets=10, num_walls=args.walls)
    print(f"\n{args.walls} walls, M in 1..10, {args.episodes} episodes, seed {args.seed}\n")
    print("| policy | % of max [95% CI] | mean return | episodes | s |")
    print("| --- | --- | --- | --- | --- |")
    for name, pol in pols:
        t0 = time.perf_counter()
        r = evaluate(pol, args.episodes, seed=args.seed, params=base)
        print(row(name, r, time.perf_counter() - t0), flush=True)
    if not args.by_m:
        return
    print(f"\n{args.walls} walls, % of max at each M ({args.by_m} episodes each)\n")
    print("| M | " + " | ".join(n for n, _ in pols) + " |")
    print("| --- |" + " --- |" * len(pols))
    for m in range(1, 11):
        cells = []
        for _, pol in pols:
            # exactly M targets (both networks read any number of slots)
            r = evaluate(pol, args.by_m, seed=args.seed,
                         params=base.replace(min_targets=m, max_targets=m))
            s = return_stats(r.episode_return, r.max_available)
            cells.append(f"{s['pct_max']:.1f}")
        print(f"| {m} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
