"""The ``detector-loop`` stage: does the formula world predict the loop with a real
detector? (issue 29, part 5)

Every policy is evaluated on the same seeded episodes in three worlds:

    formula      the thesis's formula detector (the default world)
    calibrated   the formula fitted to the frames box detector by ``reload detector
                 calibrate`` (run by the stage: its params file is in ``calibration/``)
    frames       the frames loop: first-person frames, the project's box detector
                 (``detector=frames``, the shipped weights), the association rules
    yolo         (with ``--loop-yolo WEIGHTS``) the frames loop with an ultralytics
                 YOLO model in place of the box detector (``detector=yolo-frames:PATH``;
                 the yolo extra)

Each cell is cached as the ``beyond`` stage's are (:func:`reload.reproduce.beyond.run_beyond`,
in ``OUT/cache/detector-loop/``), so a killed stage resumes from its finished cells.
``planner-search`` is slow in the frames loop, so it may run fewer episodes (the
first N of the same episode set). Output (``OUT/stages/detector-loop/``):
``loop.json`` and ``loop.md`` (the within-world tables, paired with the
hand-crafted policy, as the ``beyond`` stage writes them), ``worlds.json`` and
``worlds.md`` (the cross-world answer: each policy's paired difference between
worlds on the same episodes, the share of the formula-to-frames gap the
calibration closes, and how well the formula world's ranking predicts the frames
loop's), ``calibration/`` (the fit) and ``cells/``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from reload.reproduce.beyond import first_episodes, load_cell, run_beyond, world_slug
from reload.reproduce.pipeline import Stage, file_digest, say

WORLD_NAMES = ("formula", "calibrated", "frames")
DISPLAY = ("calibrated", "frames", "yolo")  # the tables' order of the worlds beside formula
FRAMES_WORLD = {"detector": "frames"}
POLICIES = ["handcrafted", "pretrained", "planner", "pretrained-worlds", "planner-search"]
LOOP_FULL = {"episodes": 200, "planner_episodes": 200,
             "policy_episodes": {"planner-search": 50}, "seed": 0,
             "calibration_scenes": 10_000, "calibration_seed": 0, "policies": POLICIES}
LOOP_QUICK = {"episodes": 2, "planner_episodes": 0, "policy_episodes": {}, "seed": 0,
              "calibration_scenes": 200, "calibration_seed": 0,
              "policies": ["handcrafted"]}


def calibrate_frames(out: Path, scenes: int, seed: int) -> dict[str, Any]:
    """Fit the formula to the frames detector (as ``reload detector calibrate
    --detector frames``), write its params file into ``out``; returns the
    calibrated world's options."""
    from reload.evaluate import calibrate, calibration_file
    from reload.sim.params import SimParams

    params = SimParams(detector="frames")
    command = f"reload detector calibrate --detector frames --scenes {scenes} --seed {seed}"
    t0 = time.perf_counter()
    report = calibrate.calibrate(params, scenes, seed)
    out.mkdir(parents=True, exist_ok=True)
    calibration_file.write(out, report, params, {}, command)
    fit = calibration_file.fitted_world(report, {})
    say(f"  [detector-loop] calibrated on {scenes} scenes in {time.perf_counter() - t0:.0f} s: "
        + ", ".join(f"{k}={v:.3g}" for k, v in fit.items() if k != "detector"))
    return fit


def _spearman(a: list[float], b: list[float]) -> float:
    from scipy import stats

    return float(stats.spearmanr(a, b).statistic) if len(a) >= 3 else float("nan")


def cross_worlds(cells: Path, worlds: dict[str, dict], names: list[str], seed: int
                 ) -> dict[str, Any]:
    """Per policy: each world's % of max, the paired differences calibrated - formula
    and frames - formula (same episodes), the share of the gap closed; and the
    ranking agreement (Spearman) of each world with the frames loop's."""
    from reload.evaluate import paired_comparison, summarize

    rows, pct = {}, {w: [] for w in worlds}
    for name in names:
        res = {w: load_cell(cells / world_slug(w) / f"{name}.npz", name, seed, o)
               for w, o in worlds.items()}
        n = min(r.num_episodes for r in res.values())
        res = {w: first_episodes(r, n) for w, r in res.items()}
        row: dict[str, Any] = {"episodes": n}
        for w, r in res.items():
            s = summarize(r)
            row[w] = {"pct_max": s["pct_max"], "pct_max_ci95": s["pct_max_ci95"],
                      "mean": s["mean"]}
            pct[w].append(s["pct_max"])
        mx = float(np.mean(res["formula"].max_available))
        for w in (w for w in worlds if w != "formula"):
            c = paired_comparison(res[w], res["formula"])
            row[f"{w}-formula"] = {"pct_max_difference": c["pct_max_difference"],
                                   "ci95": [100 * c["ci95"][0] / mx, 100 * c["ci95"][1] / mx],
                                   "wilcoxon_p": c["wilcoxon_p"]}
        gap = row["frames-formula"]["pct_max_difference"]
        closed = row["calibrated-formula"]["pct_max_difference"]
        row["gap_closed"] = closed / gap if abs(gap) > 1e-9 else float("nan")
        rows[name] = row
    loops = [w for w in ("frames", "yolo") if w in worlds]  # the worlds with a real detector
    rank = {lp: {w: _spearman(pct[w], pct[lp]) for w in worlds if w not in loops}
            for lp in loops}
    err = {lp: {w: float(np.mean(np.abs(np.array(pct[w]) - np.array(pct[lp]))))
                for w in worlds if w not in loops} for lp in loops}
    return {"policies": names, "worlds": list(worlds), "rows": rows,
            "spearman_with_frames": rank["frames"], "mean_abs_error_vs_frames": err["frames"],
            "spearman_with": rank, "mean_abs_error_vs": err}


def _rho(x: float) -> str:
    return "n/a (under 3 policies)" if x != x else f"{x:+.2f}"


def worlds_tables(res: dict[str, Any], command: str | None) -> list[str]:
    """The markdown of :func:`cross_worlds`."""
    others = sorted((w for w in res["worlds"] if w != "formula"),
                    key=lambda w: (DISPLAY.index(w) if w in DISPLAY else len(DISPLAY), w))
    lines = [f"Each policy on the same episodes in the {len(res['worlds'])} worlds (% of max "
             "available, 95% CI); paired differences with the formula world in percentage "
             "points (95% CI); gap closed: (calibrated - formula) / (frames - formula).", ""]
    if command:
        lines += ["Regenerate it with", "", f"    {command}", ""]
    lines += ["| policy | episodes | formula | " + " | ".join(others) + " | "
              + " | ".join(f"{w} - formula" for w in others) + " | gap closed |",
              "| --- |" + " --- |" * (3 + 2 * len(others))]

    def cell(c: dict) -> str:
        return f"{c['pct_max']:.2f} [{c['pct_max_ci95'][0]:.2f}, {c['pct_max_ci95'][1]:.2f}]"

    def diff(c: dict) -> str:
        return f"{c['pct_max_difference']:+.2f} [{c['ci95'][0]:+.2f}, {c['ci95'][1]:+.2f}]"

    for name in res["policies"]:
        r = res["rows"][name]
        lines.append(f"| {name} | {r['episodes']} | {cell(r['formula'])} | "
                     + " | ".join(cell(r[w]) for w in others) + " | "
                     + " | ".join(diff(r[f"{w}-formula"]) for w in others)
                     + f" | {100 * r['gap_closed']:.0f}% |")
    ranks = res.get("spearman_with") or {"frames": res["spearman_with_frames"]}
    errs = res.get("mean_abs_error_vs") or {"frames": res["mean_abs_error_vs_frames"]}
    for lp in ranks:
        lines += ["", f"Ranking agreement with the {lp} loop (Spearman's rho over the policies' "
                  f"% of max) and mean absolute error of % of max against the {lp} loop's: "
                  + "; ".join(f"{w}: rho {_rho(ranks[lp][w])}, error {errs[lp][w]:.2f} points"
                              for w in ranks[lp]) + "."]
    return lines


def loop_command(quick: bool, checkpoints: list[tuple[str, str]] | None = None,
                 yolo: str | None = None) -> str:
    """The command that makes the stage's tables, with the options that add to them."""
    return ("reload reproduce" + (" --quick" if quick else "") + " --out OUT --stage detector-loop"
            + "".join(f" --loop-policy {label}={path}" for label, path in checkpoints or [])
            + (f" --loop-yolo {yolo}" if yolo else ""))


def run_loop(tmp: Path, cache: Path, cfg: dict[str, Any],
             checkpoints: list[tuple[str, str]] | None = None,
             calibration: Path | None = None, yolo: str | None = None) -> dict[str, Any]:
    """Calibrate, evaluate every cell (cached), write the tables into ``tmp``;
    ``checkpoints`` (``[(label, path)]``) are learned policies added to the table;
    ``calibration``: a directory holding an earlier calibration of the same
    detector (its ``params.yaml`` is copied and used instead of calibrating again);
    ``yolo``: a YOLO weights file, whose frames loop is a fourth world."""
    import shutil

    import yaml

    from reload.fileio import atomic_write_json, atomic_write_text

    if calibration is None:
        fit = calibrate_frames(tmp / "calibration", cfg["calibration_scenes"],
                               cfg["calibration_seed"])
    else:
        shutil.copytree(calibration, tmp / "calibration", dirs_exist_ok=True)
        fit = yaml.safe_load((tmp / "calibration" / "params.yaml").read_text())["params"]
    # evaluated in this order: the slow frames loop before the calibrated world
    worlds = {"formula": {}, "frames": dict(FRAMES_WORLD),
              **({"yolo": {"detector": f"yolo-frames:{yolo}"}} if yolo else {}),
              "calibrated": fit}
    command = loop_command(cfg.get("quick", False), checkpoints, yolo)
    inner = {**cfg, "world_options": worlds, "name": "loop", "command": command}
    meta = run_beyond(tmp, cache, inner, list(checkpoints or []))
    names = meta["policies"]
    res = cross_worlds(tmp / "cells", worlds, names, cfg["seed"])
    res["world_options"] = worlds
    atomic_write_json(tmp / "worlds.json", res)
    atomic_write_text(tmp / "worlds.md", "\n".join(worlds_tables(res, command)) + "\n")
    return {"policies": names, "episodes": cfg["episodes"], "gap_closed":
            {n: res["rows"][n]["gap_closed"] for n in names},
            "spearman_with_frames": res["spearman_with_frames"]}


def detector_loop_stage(quick: bool, checkpoints: list[tuple[str, str]] | None = None,
                        cfg: dict[str, Any] | None = None, yolo: str | None = None) -> Stage:
    """The ``detector-loop`` stage (``LOOP_QUICK`` or ``LOOP_FULL``, or ``cfg``) with
    the learned ``checkpoints`` (``[(label, path)]``) beside the built-in policies,
    and the frames loop with the YOLO weights file ``yolo`` as a fourth world."""
    from reload.policies.trained import pretrained_path
    from reload.sim.boxnet import DEFAULT_WEIGHTS

    checkpoints = list(checkpoints or [])
    cfg = dict(cfg or (LOOP_QUICK if quick else LOOP_FULL), quick=quick)
    weights = file_digest(DEFAULT_WEIGHTS)
    config = {**cfg, "worlds": list(WORLD_NAMES), "frames_weights": weights,
              "pretrained": file_digest(pretrained_path()),
              "pretrained-worlds": file_digest(pretrained_path("worlds")),
              "checkpoints": [[label, file_digest(Path(p))] for label, p in checkpoints],
              "format": 1, **({"yolo": file_digest(Path(yolo))} if yolo else {})}

    def run(tmp, deps, work):
        # the cells outlive any one key; the detector's weights decide the frames
        # world's results, so they name the cache
        cache = work.parent.parent / "cache" / "detector-loop" / weights[:16]
        return run_loop(tmp, cache, cfg, checkpoints, yolo=yolo)

    return Stage("detector-loop", config, [], run)


def read_loop(stage_dir: Path) -> dict[str, Any] | None:
    f = stage_dir / "worlds.json"
    return json.loads(f.read_text()) if f.is_file() else None
