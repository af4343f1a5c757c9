"""Shipping a trained policy as the packaged ``pretrained`` policy (or, with
``--variant worlds``, as ``pretrained-worlds``).

    python -m reload.train.ship runs/ppo/best.ckpt --command "reload train ..."
    python -m reload.train.ship --reevaluate [--variant worlds]

copies the checkpoint to ``reload/pretrained/<name>.ckpt``, named after what it
is (``ppo-mlp`` for an MLP, ``ppo-set`` for a set network, ``ppo-rnn`` for one with
memory; :func:`shipped_name`) and writes its provenance beside it (same name, ``.json``):
algorithm, config, seed, steps, the training command and its wall time, the
machine it ran on (read from the machine), library versions, and the
evaluation over 1000 harness episodes (seed 0) with the same metrics as
``reload evaluate`` (bootstrap CIs, % of max available, the breakdown by number
of targets) and its paired comparison with the hand-crafted policy on the same
episodes. A policy trained in a mix of worlds (``reload train --world``) is also
evaluated so in each of its worlds (``evaluation_by_world``). Any earlier checkpoint
in the same place is removed, so one policy is shipped under each name.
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
    text = (f"{meta['algo'].upper()} ({kind}, {meta['backend']}) trained on reload's SimpleSim "
            f"with the {SimParams.from_dict(meta['sim']).observation} observation, simulator "
            f"semantics {meta.get('sim_semantics')}")
    if meta.get("init"):
        text += f", starting from {meta['init']}"
    if meta.get("worlds"):
        from reload.train.ppo_set import format_world

        text += ", in a mix of worlds: " + "; ".join(format_world(w) for w in meta["worlds"])
    return text


def evaluate_shipped(pol: Any, episodes: int = 1000) -> dict[str, Any]:
    """The provenance's measured part for policy ``pol``: its evaluation and the
    hand-crafted policy's over ``episodes`` harness episodes (seed 0), their paired
    comparison, the same in each world of a policy trained in a mix of worlds, and the
    numerics they were measured under."""
    from reload.evaluate import run_evaluation
    from reload.evaluate.metrics import paired_comparison
    from reload.train.ppo_set import format_world

    def summary(ev) -> dict[str, Any]:
        return {k: ev.summary[k] for k in ("episodes", "seed", "mean", "std", "ci95",
                                           "pct_max", "pct_max_ci95", "by_num_targets")}

    ev = run_evaluation(["handcrafted", pol], episodes, seed=0)
    out: dict[str, Any] = {
        "evaluation_sim_numerics": provenance.simulator()["sim_numerics"],
        "evaluation": summary(ev[pol.name]),
        "handcrafted_evaluation": summary(ev["handcrafted"]),
        "vs_handcrafted": paired_comparison(ev[pol.name].results, ev["handcrafted"].results),
    }
    by_world = {}
    for world in pol.meta.get("worlds") or []:
        w = run_evaluation(["handcrafted", pol], episodes, seed=0, env_options=world)
        s = w[pol.name].summary
        by_world[format_world(world)] = {
            **{k: s[k] for k in ("episodes", "mean", "ci95", "pct_max", "pct_max_ci95")},
            "handcrafted_pct_max": w["handcrafted"].summary["pct_max"],
            "vs_handcrafted": paired_comparison(w[pol.name].results, w["handcrafted"].results)}
    if by_world:
        out["worlds"] = pol.meta["worlds"]
        out["evaluation_by_world"] = by_world
    return out


def ship(checkpoint: str | Path, command: str, wall_time_s: float | None = None,
         episodes: int = 1000, variant: str | None = None) -> Path:
    from reload.policies import trained

    pol = trained.load_policy(checkpoint)
    data = Path(checkpoint).read_bytes()
    if len(data) >= MAX_BYTES:
        raise ValueError(f"{checkpoint}: {len(data)} bytes; a shipped policy must be < 5 MB")
    pol.name = "pretrained"
    measured = evaluate_shipped(pol, episodes)
    meta = pol.meta
    run_dir = Path(checkpoint).parent
    result_json = run_dir / "result.json"
    if wall_time_s is None and result_json.is_file():
        wall_time_s = json.loads(result_json.read_text()).get("wall_time_s")
    dest = trained.pretrained_dir(variant) / f"{shipped_name(meta)}.ckpt"
    dest.parent.mkdir(parents=True, exist_ok=True)
    prov = {
        "file": dest.name, "bytes": len(data), "what": describe(meta),
        "algo": meta["algo"], "backend": meta["backend"], "network": meta.get("network"),
        "seed": meta["seed"], "steps": meta["step"], "config": meta["config"],
        "training_eval_return": meta.get("eval_return"), "versions": meta.get("versions"),
        # trained under the checkpoint's numerics, evaluated here under this reload's
        "trained_sim_numerics": meta.get("sim_numerics", 1),
        "training_wall_time_s": wall_time_s, "command": command, "machine": provenance.machine(),
        **measured,
    }
    for old in trained.pretrained_dir(variant).glob("*.ckpt"):
        if old.name != dest.name:
            old.unlink()
            old.with_suffix(".json").unlink(missing_ok=True)
    atomic_write_bytes(dest, data)
    atomic_write_bytes(dest.with_suffix(".json"), json.dumps(prov, indent=2).encode())
    print(format_provenance(prov))
    return dest


def reevaluate(variant: str | None = None, episodes: int = 1000) -> Path:
    """Measure a shipped policy again under this reload (after a numerics change):
    its provenance keeps what describes the training and gets the new measured part;
    the replaced evaluation's headline figures move to ``earlier_evaluations``, so the
    file says what was measured under which numerics."""
    from reload.policies import trained

    pol = trained.pretrained_policy(variant)
    pol.name = "pretrained"
    path = trained.pretrained_path(variant).with_suffix(".json")
    prov = json.loads(path.read_text())
    old = prov["evaluation"]
    earlier = prov.get("earlier_evaluations", []) + [{
        "sim_numerics": prov.get("evaluation_sim_numerics", 1), "machine": prov["machine"],
        **{k: old[k] for k in ("episodes", "seed", "mean", "std", "ci95", "pct_max",
                               "pct_max_ci95")}}]
    prov.update(evaluate_shipped(pol, episodes))
    prov["earlier_evaluations"] = earlier
    prov["evaluation_machine"] = provenance.machine()
    atomic_write_bytes(path, json.dumps(prov, indent=2).encode())
    print(format_provenance(prov))
    return path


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
    for world, w in p.get("evaluation_by_world", {}).items():
        c = w["vs_handcrafted"]
        lines.append(f"  world {world}: {w['pct_max']:.2f}% of max (hand-crafted "
                     f"{w['handcrafted_pct_max']:.2f}%), {c['pct_max_difference']:+.2f} points")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="ship a checkpoint as the pretrained policy")
    ap.add_argument("checkpoint", nargs="?", help="the run's checkpoint to ship")
    ap.add_argument("--command", help="the command that trained it")
    ap.add_argument("--reevaluate", action="store_true",
                    help="measure the shipped policy (of --variant) again under this reload")
    ap.add_argument("--wall-time", type=float, default=None)
    ap.add_argument("--variant", choices=sorted(trained_variants()), default=None,
                    help="ship beside the main policy (worlds: as pretrained-worlds)")
    a = ap.parse_args()
    if a.reevaluate:
        reevaluate(a.variant)
    elif a.checkpoint and a.command:
        ship(a.checkpoint, a.command, a.wall_time, variant=a.variant)
    else:
        ap.error("give CHECKPOINT and --command, or --reevaluate")


def trained_variants() -> list[str]:
    from reload.policies.trained import PRETRAINED_VARIANTS

    return list(PRETRAINED_VARIANTS)


if __name__ == "__main__":
    main()
