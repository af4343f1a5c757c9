"""Shipping a trained policy as the packaged ``pretrained`` policy.

    python -m reload.train.ship runs/ppo/best.ckpt --command "reload train ..."

copies the checkpoint to ``reload/pretrained/<name>.ckpt``, named after what it
is (``ppo-mlp`` for an MLP, ``ppo-set`` for a set network, ``ppo-rnn`` for one with
memory; :func:`shipped_name`) and writes its provenance beside it (same name, ``.json``):
algorithm, config, seed, steps, the training command and its wall time, the
machine it ran on (read from the machine), library versions, and the
evaluation over 1000 harness episodes (seed 0) with the same metrics as
``reload evaluate`` (bootstrap CIs, % of max available, the breakdown by number
of targets) and its paired comparison with the hand-crafted policy on the same
episodes. Any earlier shipped checkpoint is removed, so one policy is shipped.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from reload import provenance
from reload.fileio import atomic_write_bytes
from reload.sim.params import SimParams

MAX_BYTES = 5 * 1024 * 1024


def shipped_name(meta: dict[str, Any]) -> str:
    """The shipped file's stem: the algorithm, and for an MLP (rejax, sb3) ``-mlp``."""
    return meta["algo"] if meta.get("network") else f"{meta['algo']}-mlp"


def describe(meta: dict[str, Any]) -> str:
    """What a policy checkpoint is, in one line."""
    net = meta.get("network")
    if net:
        memory = "with a GRU memory, " if net["recurrent"] else ""
        kind = f"set network over the target slots ({memory}hidden {net['hidden']})"
    else:
        kind = "MLP policy"
    return (f"{meta['algo'].upper()} ({kind}, {meta['backend']}) trained on reload's SimpleSim "
            f"with the {SimParams.from_dict(meta['sim']).observation} observation, simulator "
            f"semantics {meta.get('sim_semantics')}")


def ship(checkpoint: str | Path, command: str, wall_time_s: float | None = None,
         episodes: int = 1000) -> Path:
    from reload.evaluate import run_evaluation
    from reload.evaluate.metrics import paired_comparison
    from reload.policies import trained

    pol = trained.load_policy(checkpoint)
    data = Path(checkpoint).read_bytes()
    if len(data) >= MAX_BYTES:
        raise ValueError(f"{checkpoint}: {len(data)} bytes; a shipped policy must be < 5 MB")
    pol.name = "pretrained"
    ev = run_evaluation(["handcrafted", pol], episodes, seed=0)
    meta = pol.meta
    run_dir = Path(checkpoint).parent
    result_json = run_dir / "result.json"
    if wall_time_s is None and result_json.is_file():
        wall_time_s = json.loads(result_json.read_text()).get("wall_time_s")
    dest = trained.pretrained_dir() / f"{shipped_name(meta)}.ckpt"
    summary = ev["pretrained"].summary
    prov = {
        "file": dest.name, "bytes": len(data), "what": describe(meta),
        "algo": meta["algo"], "backend": meta["backend"], "network": meta.get("network"),
        "seed": meta["seed"], "steps": meta["step"], "config": meta["config"],
        "training_eval_return": meta.get("eval_return"), "versions": meta.get("versions"),
        "training_wall_time_s": wall_time_s, "command": command, "machine": provenance.machine(),
        "evaluation": {k: summary[k] for k in ("episodes", "seed", "mean", "std", "ci95",
                                               "pct_max", "pct_max_ci95", "by_num_targets")},
        "vs_handcrafted": paired_comparison(ev["pretrained"].results,
                                            ev["handcrafted"].results),
    }
    for old in trained.pretrained_dir().glob("*.ckpt"):
        if old.name != dest.name:
            old.unlink()
            old.with_suffix(".json").unlink(missing_ok=True)
    atomic_write_bytes(dest, data)
    atomic_write_bytes(dest.with_suffix(".json"), json.dumps(prov, indent=2).encode())
    print(format_provenance(prov))
    return dest


def format_provenance(p: dict[str, Any]) -> str:
    e, c = p["evaluation"], p["vs_handcrafted"]
    lines = [f"{p['file']}: {p['what']}",
             f"  {e['mean']:.1f} (95% CI {e['ci95'][0]:.1f}..{e['ci95'][1]:.1f}), "
             f"{e['pct_max']:.2f}% of max available over {e['episodes']} episodes (seed 0)",
             f"  vs hand-crafted: {c['mean_difference']:+.1f} per episode "
             f"[{c['ci95'][0]:+.1f}, {c['ci95'][1]:+.1f}], {c['pct_max_difference']:+.2f} points "
             f"of max, better in {100 * c['a_wins']:.0f}% of episodes"]
    for m, b in e["by_num_targets"].items():
        lines.append(f"  M={m}: {b['mean']:.1f} ({b['pct_max']:.2f}%, {b['episodes']} episodes)")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="ship a checkpoint as the pretrained policy")
    ap.add_argument("checkpoint")
    ap.add_argument("--command", required=True, help="the command that trained it")
    ap.add_argument("--wall-time", type=float, default=None)
    a = ap.parse_args()
    ship(a.checkpoint, a.command, a.wall_time)


if __name__ == "__main__":
    main()
