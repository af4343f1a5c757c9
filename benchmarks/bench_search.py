"""Search's gain and cost: a trained set network with and without search.

    python benchmarks/bench_search.py CHECKPOINT [--episodes 100] [--simulations 8 16]
    python benchmarks/bench_search.py CHECKPOINT --simulations --planner-search 4 8 [--interval 100]

Runs the same harness episodes (seed 0) with the network alone and with
:class:`reload.policies.search.SearchPolicy` at each number of simulations, and
(``--planner-search S ...``) the planner alone and
:class:`reload.policies.search.OptionSearchPolicy` with S simulated futures per
option. It prints % of max available and the wall time per decision (episodes
run batched; time per decision = warm wall time / (episodes x mean budget)).
Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import time

import reload  # noqa: F401
from reload.evaluate.harness import evaluate
from reload.evaluate.metrics import summarize
from reload.policies import get_policy
from reload.policies.search import OptionSearchPolicy, SearchPolicy


def timed(policy, episodes: int):
    # compile (and run) one batch of the width the timed run uses; a policy without
    # a cache key compiles again in the timed run
    evaluate(policy, min(episodes, policy.max_batch or 250, 250), 0)
    t0 = time.perf_counter()
    r = evaluate(policy, episodes, 0)
    return r, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--simulations", type=int, nargs="*", default=[8, 16])
    ap.add_argument("--oracle", action="store_true",
                    help="also search with the targets' true facings (an oracle's model)")
    ap.add_argument("--gumbel-scale", type=float, nargs="+", default=[0.0],
                    help="root Gumbel noise scales to try (0: deterministic; 1: mctx's default)")
    ap.add_argument("--model-samples", type=int, default=1,
                    help="detector draws averaged at each expansion of the search")
    ap.add_argument("--planner-search", type=int, nargs="*", default=[], metavar="S",
                    help="also the planner and the search over the network and the planner "
                         "with S simulated futures per option")
    ap.add_argument("--interval", type=int, nargs="*", default=[], metavar="N",
                    help="also the search over the network and the planner deciding again "
                         "every N steps (with the largest S of --planner-search)")
    args = ap.parse_args()
    base = get_policy(args.checkpoint)
    print(f"load average {os.getloadavg()[0]:.2f}; {args.episodes} episodes, seed 0; "
          f"{args.model_samples} model sample(s) per expansion")
    rows = [("network", base)]
    for g in args.gumbel_scale:
        tag = f" g{g:g}" if len(args.gumbel_scale) > 1 else ""
        rows += [(f"search x{n}{tag}", SearchPolicy(base, n, gumbel_scale=g,
                                                       model_samples=args.model_samples))
                 for n in args.simulations]
        if args.oracle:
            rows += [(f"oracle search x{n}{tag}",
                      SearchPolicy(base, n, know_facings=True, gumbel_scale=g,
                                   model_samples=args.model_samples))
                     for n in args.simulations]
    if args.planner_search:
        rows += [("planner", get_policy("planner"))]
        rows += [(f"planner-search x{n}", OptionSearchPolicy(base, n))
                 for n in args.planner_search]
        s = max(args.planner_search)
        rows += [(f"planner-search x{s} every {k}", OptionSearchPolicy(base, s, interval=k))
                 for k in args.interval]
    for label, pol in rows:
        r, wall = timed(pol, args.episodes)
        s = summarize(r)
        decisions = float(r.budget.sum())
        print(f"{label:>20}: {s['pct_max']:.2f}% of max (CI {s['pct_max_ci95'][0]:.2f}.."
              f"{s['pct_max_ci95'][1]:.2f}), {wall:.1f} s warm, "
              f"{1e3 * wall / decisions:.3f} ms per decision", flush=True)


if __name__ == "__main__":
    main()
