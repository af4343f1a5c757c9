"""Summaries of a trained policy, and shipping one as the packaged planner.

    PYTHONPATH=src python -m reload.train.ship runs/ppo/best.ckpt --command "..."

copies the checkpoint to ``reload/pretrained/planner.ckpt`` and writes its
provenance, ``reload/pretrained/planner.json``: algorithm, config, seed, steps,
training wall time on this machine, and the evaluation over 1000 harness
episodes (seed 0) with mean, 95% CI, % of max available and the breakdown by
number of targets.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from reload.fileio import atomic_write_bytes


def summarize(res) -> dict[str, Any]:
    """Mean, 95% CI of the mean, % of max available, overall and per M."""

    def block(mask) -> dict[str, Any]:
        r = res.episode_return[mask]
        n = int(r.size)
        sd = float(r.std(ddof=1)) if n > 1 else 0.0
        half = 1.96 * sd / math.sqrt(n) if n > 1 else float("nan")
        return {"episodes": n, "mean": float(r.mean()), "std": sd,
                "ci95": [float(r.mean() - half), float(r.mean() + half)],
                "pct_of_max": float(100 * r.mean() / res.max_available[mask].mean())}

    out = block(np.ones(res.num_episodes, bool))
    out["by_num_targets"] = {int(m): block(res.num_targets == m)
                             for m in np.unique(res.num_targets)}
    out["seed"] = res.seed
    return out


def format_summary(name: str, s: dict[str, Any]) -> str:
    lines = [f"{name}: {s['mean']:.1f} (95% CI {s['ci95'][0]:.1f}..{s['ci95'][1]:.1f}), "
             f"{s['pct_of_max']:.2f}% of max available over {s['episodes']} episodes"]
    for m, b in s["by_num_targets"].items():
        lines.append(f"  M={m}: {b['mean']:.1f} +- {1.96 * b['std'] / math.sqrt(b['episodes']):.1f}"
                     f" ({b['pct_of_max']:.2f}%, {b['episodes']} episodes)")
    return "\n".join(lines)


def ship(checkpoint: str | Path, command: str, wall_time_s: float | None = None,
         episodes: int = 1000) -> Path:
    from reload.evaluate.harness import evaluate
    from reload.train import checkpoint as ckpt

    pol = ckpt.load_policy(checkpoint)
    dest = ckpt.pretrained_path()
    data = Path(checkpoint).read_bytes()
    if len(data) >= 5 * 1024 * 1024:
        raise ValueError(f"{checkpoint}: {len(data)} bytes; the shipped planner must be < 5 MB")
    res = evaluate(pol, episodes, seed=0)
    meta = pol.meta
    run_dir = Path(checkpoint).parent
    result_json = run_dir / "result.json"
    if wall_time_s is None and result_json.is_file():
        wall_time_s = json.loads(result_json.read_text()).get("wall_time_s")
    prov = {
        "file": dest.name, "bytes": len(data), "algo": meta["algo"], "backend": meta["backend"],
        "seed": meta["seed"], "steps": meta["step"], "config": meta["config"],
        "training_eval_return": meta.get("eval_return"), "versions": meta.get("versions"),
        "training_wall_time_s": wall_time_s, "command": command,
        "machine": "2-core CPU (shared), no GPU",
        "evaluation": summarize(res),
    }
    atomic_write_bytes(dest, data)
    atomic_write_bytes(dest.with_suffix(".json"), json.dumps(prov, indent=2).encode())
    print(format_summary("pretrained", prov["evaluation"]))
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description="ship a checkpoint as the pre-trained planner")
    ap.add_argument("checkpoint")
    ap.add_argument("--command", required=True, help="the command that trained it")
    ap.add_argument("--wall-time", type=float, default=None)
    a = ap.parse_args()
    ship(a.checkpoint, a.command, a.wall_time)


if __name__ == "__main__":
    main()
