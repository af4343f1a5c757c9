"""Evaluation speed and the baselines' figures (issue #3).

    python benchmarks/bench_eval.py [--episodes 1000] [--policy handcrafted ...]

Times 1000 episodes of each policy through the harness (compilation included,
as a user would see it, and again warm), and prints mean, std and % of max
available. Targets on the 2-core reference machine (issue #19): 1000
hand-crafted episodes in under 2 s, 1000 planner episodes in under 15 s. The
load average is printed with each line: on a shared machine, compare figures
measured back to back only.
"""

from __future__ import annotations

import argparse
import os
import time

import reload  # noqa: F401
from reload.evaluate.harness import evaluate
from reload.evaluate.metrics import summarize


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", action="append", default=None)
    args = ap.parse_args()
    for name in args.policy or ["handcrafted", "random"]:
        t0 = time.perf_counter()
        r = evaluate(name, args.episodes, args.seed)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        evaluate(name, args.episodes, args.seed)
        warm = time.perf_counter() - t0
        s = summarize(r)
        by = "  ".join(f"M={m}: {v['mean']:.0f} ({v['pct_max']:.1f}%)"
                       for m, v in s["by_num_targets"].items())
        load = "/".join(f"{x:.2f}" for x in os.getloadavg())
        print(f"{name:>12}: {args.episodes} episodes in {cold:.1f} s (warm {warm:.1f} s, "
              f"load {load}); "
              f"return {s['mean']:.2f} +- {s['std']:.2f}, 95% CI [{s['ci95'][0]:.1f}, "
              f"{s['ci95'][1]:.1f}], {s['pct_max']:.2f}% of max available\n"
              f"{'':>14}{by}")


if __name__ == "__main__":
    main()
