"""The detector-loop stage's policies in one more world, a params file (e.g. the formula
fitted to a detector by ``reload detector calibrate``), on the stage's episodes, against
the stage's formula world and one of its loop worlds (docs/detector-loop.md, "With YOLO in
the loop"):

    python benchmarks/loop_world_from_fit.py OUT/stages/detector-loop FIT/params.yaml \\
        [--loop yolo] [--checkpoint LABEL=PATH ...]

Per policy: % of max in the three worlds (95% CI), the paired differences with the
formula world, and the share of the formula-to-loop gap the params' world closes; then
Spearman's rho and the mean absolute error of each against the loop. The stage's
checkpointed policies need ``--checkpoint`` with their stage labels. Prints JSON lines;
writes nothing.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import yaml
from scipy import stats

from reload.evaluate import evaluate, paired_comparison, summarize
from reload.policies import get_policy
from reload.reproduce.beyond import first_episodes, load_cell, world_slug
from reload.sim.params import SimParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stage", type=Path)
    ap.add_argument("params", type=Path)
    ap.add_argument("--loop", default="yolo", help="the stage's world to predict")
    ap.add_argument("--checkpoint", action="append", default=[], metavar="LABEL=PATH")
    args = ap.parse_args()
    fit = yaml.safe_load(args.params.read_text())["params"]
    worlds = json.loads((args.stage / "worlds.json").read_text())
    specs = dict(c.split("=", 1) for c in args.checkpoint)
    seed, loop, pct = 0, args.loop, {"formula": [], args.loop: [], "fit": []}
    for name in worlds["policies"]:
        n = worlds["rows"][name]["episodes"]
        res = {w: first_episodes(load_cell(args.stage / "cells" / world_slug(w) / f"{name}.npz",
                                           name, seed, worlds["world_options"][w]), n)
               for w in ("formula", loop)}
        pol = get_policy(specs.get(name, name))
        pol.name = name
        t0 = time.perf_counter()
        res["fit"] = evaluate(pol, n, seed, SimParams(**fit))
        mx = float(np.mean(res["formula"].max_available))
        row = {"policy": name, "episodes": n, "seconds": round(time.perf_counter() - t0, 1)}
        for w, r in res.items():
            s = summarize(r)
            row[w] = [s["pct_max"], *s["pct_max_ci95"]]
            pct[w].append(s["pct_max"])
        for w in (loop, "fit"):
            c = paired_comparison(res[w], res["formula"])
            row[f"{w} - formula"] = [c["pct_max_difference"], 100 * c["ci95"][0] / mx,
                                     100 * c["ci95"][1] / mx]
        row["gap closed"] = row["fit - formula"][0] / row[f"{loop} - formula"][0]
        print(json.dumps(row), flush=True)
    print(json.dumps({f"spearman_with_{loop}": {w: float(stats.spearmanr(pct[w], pct[loop])
                                                         .statistic) for w in ("formula", "fit")},
                      f"mean_abs_error_vs_{loop}": {
                          w: float(np.mean(np.abs(np.array(pct[w]) - np.array(pct[loop]))))
                          for w in ("formula", "fit")}}))


if __name__ == "__main__":
    main()
