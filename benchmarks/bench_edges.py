"""Every documented range's edge value (the ``SimParams`` docstring) through a short
evaluation: one row per edge, the seconds of the first evaluation (compilation
included, what ``reload evaluate -e KEY=VALUE --episodes 2`` costs) and of the
same evaluation again (compiled), and whether every return is finite.

    python benchmarks/bench_edges.py [--policy handcrafted] [--episodes 2] [--only TEXT]
                                     [--skip TEXT] [--from LABEL]

Timings are of one run on a shared machine: give ``uptime``'s load with them
(docs/reliability.md has the table).
"""

from __future__ import annotations

import argparse
import math
import os
import time

#: (label, -e options): the edges of every range in SimParams's docstring
EDGES: list[tuple[str, list[str]]] = [
    ("defaults", []),
    ("world_size=1e6", ["world_size=1e6"]),
    ("world_size=50.001", ["world_size=50.001", "linear_step=20"]),
    ("max_targets=64", ["max_targets=64"]),
    ("max_targets=1", ["max_targets=1"]),
    ("min_targets=max_targets=64", ["max_targets=64", "min_targets=64"]),
    ("max_budget=100000", ["max_budget=100000"]),
    ("max_budget=1", ["max_budget=1"]),
    ("min_budget=max_budget=100000", ["max_budget=100000", "min_budget=100000"]),
    ("num_walls=64", ["num_walls=64"]),
    ("num_walls=64 solid_targets max_targets=64",
     ["num_walls=64", "solid_targets=true", "max_targets=64"]),
    ("wall_min_size=wall_max_size=400", ["num_walls=1", "wall_min_size=400",
                                         "wall_max_size=400"]),
    ("num_classes=1000", ["num_classes=1000"]),
    ("num_classes=2", ["num_classes=2"]),
    ("fov=0.001", ["fov=0.001"]),
    ("fov=179.999", ["fov=179.999"]),
    ("linear_step=500 angular_step=180", ["linear_step=500", "angular_step=180"]),
    ("linear_step=0 angular_step=0", ["linear_step=0", "angular_step=0"]),
    ("discrete_move=500 discrete_turn=180", ["action=discrete", "discrete_move=500",
                                            "discrete_turn=180"]),
    ("distance_weight=1e6 orientation_weight=0", ["distance_weight=1e6",
                                                  "orientation_weight=0"]),
    ("distance_weight=0 orientation_weight=1e6", ["distance_weight=0",
                                                  "orientation_weight=1e6"]),
    ("distance_falloff=50", ["distance_falloff=50"]),
    ("distance_falloff=0", ["distance_falloff=0"]),
    ("noise_std=10", ["noise_std=10"]),
    ("noise_std=0", ["noise_std=0"]),
    ("under_robot_eps=24.999", ["under_robot_eps=24.999"]),
    ("reward_scale=1e6", ["reward_scale=1e6"]),
    ("reference_min_entropy=0.999", ["reference_min_entropy=0.999"]),
    ("solid_targets max_targets=64", ["solid_targets=true", "max_targets=64"]),
    ("known_targets=false", ["known_targets=false"]),
]


def run_edge(policy: str, options: list[str], episodes: int) -> tuple[float, float, bool]:
    """(first evaluation's seconds, the same again, every return finite)."""
    from reload.evaluate import run_evaluation

    t0 = time.perf_counter()
    run_evaluation([policy], episodes=episodes, seed=0, env_options=options)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = run_evaluation([policy], episodes=episodes, seed=0, env_options=options)
    again = time.perf_counter() - t0
    rets = out[next(iter(out))].results.episode_return
    return first, again, all(math.isfinite(float(r)) for r in rets)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="handcrafted")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--only", default=None, help="only rows whose label contains this")
    ap.add_argument("--skip", default=None, help="leave out rows whose label contains this")
    ap.add_argument("--from", dest="start", default=None, help="start at this row's label")
    args = ap.parse_args()
    print(f"load before: {os.getloadavg()[0]:.1f} (1-min); policy {args.policy}, "
          f"{args.episodes} episodes")
    print("| edge | first evaluation (s, compile included) | again (s) | returns finite |")
    print("|---|---:|---:|---|")
    labels = [label for label, _ in EDGES]
    rows = EDGES[labels.index(args.start):] if args.start else EDGES
    for label, opts in rows:
        if (args.only and args.only not in label) or (args.skip and args.skip in label):
            continue
        try:
            first, again, finite = run_edge(args.policy, opts, args.episodes)
        except Exception as e:  # a row that fails says so; the others still run
            print(f"| `{label}` | failed: {type(e).__name__}: {e} | | |", flush=True)
            continue
        print(f"| `{label}` | {first:.1f} | {again:.2f} | {'yes' if finite else 'NO'} |",
              flush=True)
    print(f"load after: {os.getloadavg()[0]:.1f} (1-min)")


if __name__ == "__main__":
    main()
