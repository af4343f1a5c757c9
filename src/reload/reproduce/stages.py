"""The thesis's Chapter 5 as stages of a :class:`~reload.reproduce.pipeline.Pipeline`:
training runs, evaluations of the baselines and of each run's best checkpoint,
the figures and the report (:mod:`reload.reproduce.report`)."""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from reload.reproduce.beyond import beyond_stage
from reload.reproduce.detector_loop import LOOP_QUICK, detector_loop_stage
from reload.reproduce.pipeline import Heartbeat, Stage, file_digest, say
from reload.reproduce.report import REPORT_SECTIONS, write_report
from reload.reproduce.thesis import FULL, QUICK, TRAIN_RUNS, available_baselines


def _train_stage(suffix: str, timesteps: int, seeds: int,
                 config: dict[str, Any] | None = None) -> Stage:
    algo, observation = TRAIN_RUNS[suffix]

    def run(tmp: Path, deps: dict[str, Path], work: Path) -> dict[str, Any]:
        from reload.train import train

        resume = (work / "state.ckpt").exists() or any(work.glob("**/state*.ckpt"))
        res = train(algo, timesteps, seeds=seeds, out_dir=work, observation=observation,
                    config=config, resume=resume,
                    progress=lambda s: print(f"  [train-{suffix}] {s}", file=sys.stderr,
                                             flush=True))
        for item in work.iterdir():
            shutil.move(str(item), tmp / item.name)
        meta = res.to_json()
        rel = lambda p: str(Path(p).relative_to(work)) if p else None  # noqa: E731
        meta["best_checkpoint"] = rel(res.best_checkpoint)
        for k in ("run_dir", "curves_csv", "tensorboard_dir"):
            meta[k] = rel(meta[k])
        meta.pop("checkpoints", None)
        meta.pop("best_checkpoints", None)
        return meta

    key = {"algo": algo, "observation": observation, "timesteps": timesteps, "seeds": seeds}
    if config is not None:  # (the packaged config's runs keep the keys they always had)
        key["config"] = config
    return Stage(f"train-{suffix}", key, [], run)



def evaluate_policies(policies: list, names: list[str], tmp: Path, episodes: int, seed: int,
                      record_paths: int, stage: str = "eval") -> dict[str, Any]:
    """Evaluate each policy on the same episodes into ``tmp/<name>/`` (as
    :func:`reload.evaluate.run_evaluation` does), printing progress lines to stderr:
    one when a policy starts, one per finished batch of episodes, one every 20 s in
    between, one with its result."""
    from reload.evaluate import evaluate, save_results, summarize
    from reload.policies import get_policy
    from reload.sim.params import SimParams

    out = {}
    for i, (spec, name) in enumerate(zip(policies, names, strict=True)):
        pol = get_policy(spec)
        pol.name = name
        head = f"  [{stage}] {name} ({i + 1}/{len(names)})"
        say(f"{head}: evaluating {episodes} episodes")
        t0 = time.perf_counter()

        def batch_done(done, total, head=head, t0=t0):
            if done < total:
                say(f"{head}: {done}/{total} episodes, {time.perf_counter() - t0:.0f} s")

        with Heartbeat(lambda dt, head=head: f"{head}: still running, {dt:.0f} s"):
            r = evaluate(pol, episodes, seed, SimParams(), record_paths=record_paths,
                         progress=batch_done)
        s = summarize(r)
        save_results(r, tmp / _safe_name(name), s)
        say(f"{head}: done in {time.perf_counter() - t0:.1f} s, mean return {s['mean']:.1f} "
             f"({s['pct_max']:.2f}% of max available)")
        out[name] = {"mean": s["mean"], "std": s["std"], "pct_max": s["pct_max"]}
    return out


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _eval_baselines_stage(cfg: dict[str, Any]) -> Stage:
    names = available_baselines()
    from reload.policies.trained import pretrained_path

    # the shipped policy is part of the stage's inputs: a new file reruns the stage
    shipped = file_digest(pretrained_path())

    def run(tmp, deps, work):
        return evaluate_policies(names, names, tmp, cfg["episodes"], cfg["eval_seed"],
                                 cfg["record_paths"], stage="eval-baselines")

    return Stage("eval-baselines", {"policies": names, "episodes": cfg["episodes"],
                                    "seed": cfg["eval_seed"], "pretrained": shipped,
                                    "record_paths": cfg["record_paths"]}, [], run)


def _eval_trained_stage(suffix: str, cfg: dict[str, Any]) -> Stage:
    train_name = f"train-{suffix}"

    def run(tmp, deps, work):
        meta = json.loads((deps[train_name] / "stage.json").read_text())["meta"]
        ckpt = deps[train_name] / meta["best_checkpoint"]
        return evaluate_policies([str(ckpt)], [suffix], tmp, cfg["episodes"], cfg["eval_seed"],
                                 cfg["record_paths"], stage=f"eval-{suffix}")

    return Stage(f"eval-{suffix}", {"episodes": cfg["episodes"], "seed": cfg["eval_seed"],
                                    "record_paths": cfg["record_paths"]}, [train_name], run)


def _figures_stage(deps: list[str]) -> Stage:
    def run(tmp, dep_dirs, work):
        from reload.render.figures import plot_all

        # every dependency lives in OUT/stages/, the tree plot_all searches
        made = plot_all(tmp.parent, tmp)
        out = {}
        for k, v in made.items():
            p = Path(v) if isinstance(v, (str, Path)) else None
            if p is not None and p.is_file() and p.resolve().is_relative_to(tmp.resolve()):
                out[k] = str(p.resolve().relative_to(tmp.resolve()))
            else:
                out[k] = v if str(v).startswith("skipped") else f"skipped: {v}"
        return out

    # format 2: figures of short training runs say so and are scaled to their data
    return Stage("figures", {"figures": "all", "format": 2}, deps, run)


def build_stages(quick: bool, seeds: int,
                 beyond_policies: list[tuple[str, str]] | None = None,
                 budget: dict[str, Any] | None = None,
                 loop_policies: list[tuple[str, str]] | None = None,
                 loop_yolo: str | None = None) -> list[Stage]:
    """Every stage of a run, in dependency order: ``QUICK`` or ``FULL`` training
    budgets, ``seeds`` training seeds per run; ``beyond_policies`` (``[(label,
    checkpoint)]``) are the learned policies the ``beyond`` stage adds to its table,
    ``loop_policies`` those the ``detector-loop`` stage adds to its, and ``loop_yolo``
    a YOLO weights file whose frames loop it adds as a world.
    ``budget`` replaces ``QUICK``/``FULL`` (the same keys, and optionally
    ``train_config``, each run's config overrides by stage suffix, ``beyond``, the
    beyond stage's episodes, and ``detector_loop``, the detector-loop stage's; a
    budget without it gets the quick detector-loop): a smaller pipeline through the
    same code, e.g. for tests."""
    cfg = budget or (QUICK if quick else FULL)
    configs = cfg.get("train_config", {})
    stages = [_train_stage(s, cfg["timesteps"][s], seeds, configs.get(s)) for s in TRAIN_RUNS]
    stages.append(_eval_baselines_stage(cfg))
    stages += [_eval_trained_stage(s, cfg) for s in TRAIN_RUNS]
    evals = ["eval-baselines"] + [f"eval-{s}" for s in TRAIN_RUNS]
    trains = [f"train-{s}" for s in TRAIN_RUNS]
    stages.append(_figures_stage(trains + evals))
    # issue 14's worlds (its cells are not episodes.csv files: the figures stage reads
    # every one below OUT/stages/, and these are not the thesis's world)
    stages.append(beyond_stage(quick, beyond_policies, cfg.get("beyond")))
    # issue 29's three worlds: formula, calibrated formula, frames loop (not in the
    # report: its table is docs/detector-loop.md's)
    loop_cfg = cfg.get("detector_loop") or (LOOP_QUICK if budget is not None else None)
    stages.append(detector_loop_stage(quick, loop_policies, loop_cfg, loop_yolo))
    # format 2: says which policies are untrained or shipped, figures beside report.md
    stages.append(Stage("report", {"quick": quick, "seeds": seeds, "format": 2,
                                   "sections": REPORT_SECTIONS},
                        trains + evals + ["figures", "beyond"],
                        lambda tmp, deps, work: write_report(tmp, deps, work, quick)))
    return stages

