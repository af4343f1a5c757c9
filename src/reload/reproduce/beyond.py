"""The ``beyond`` stage: the policies in the worlds past the thesis's limits (issue 14).

Every policy is evaluated on the same seeded episodes in each of five worlds, each a
set of :class:`~reload.sim.params.SimParams` overrides, applied as ``reload evaluate
-e KEY=VALUE`` applies them (:func:`reload.evaluate.parse_env_options`):

    plain            the thesis's world
    2 walls          num_walls=2
    4 walls          num_walls=4
    solid targets    solid_targets=true
    unknown targets  known_targets=false

The planner is slow with walls, so it may run fewer episodes (``planner_episodes``):
the first N of the same episode set (episode ``e`` is drawn from ``fold_in(seed, e)``
whatever the number of episodes), and its paired difference with the hand-crafted
policy is over those N. ``--quick`` leaves it and ``pretrained-worlds`` out
(``planner_episodes`` 0): compiling the planner takes 20 to 70 s per world on a shared
2-core machine, where the hand-crafted and pretrained policies take 8 to 30 s each
per world (16 episodes).

Output (``OUT/stages/beyond/``): ``beyond.json`` (each cell's summary and paired
difference with the hand-crafted policy), ``beyond.md`` (the tables, as the report
shows them) and ``cells/<world>/<policy>.npz`` (each cell's per-episode results).
No ``episodes.csv``: the figures stage reads every ``episodes.csv`` below
``OUT/stages/`` and these are not the thesis's world.

Cells are cached in ``OUT/cache/beyond/<world>/<policy>-<hash>.npz``, the hash of
what decides their results: the world's options, the policy (its name, or the bytes of
its checkpoint), the number of episodes, the seed and the package version. A killed
stage resumes from the cells it had finished, and a table with one more checkpoint
evaluates only that checkpoint. Delete ``OUT/cache/`` to evaluate everything again.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from reload.reproduce.pipeline import Heartbeat, Stage, file_digest, say, stage_hash

#: world name -> SimParams overrides (as ``reload evaluate -e KEY=VALUE``)
WORLDS: dict[str, dict[str, Any]] = {
    "plain": {},
    "2 walls": {"num_walls": 2},
    "4 walls": {"num_walls": 4},
    "solid targets": {"solid_targets": True},
    "unknown targets": {"known_targets": False},
}
#: the policies every table has (the learned ones given as checkpoints come after)
POLICIES = ["handcrafted", "planner", "pretrained", "pretrained-worlds"]
#: the shipped policies, known by their files' bytes: name -> variant of pretrained_path
SHIPPED = {"pretrained": None, "pretrained-worlds": "worlds"}
BASELINE = "handcrafted"  # the paired differences are against it
BEYOND_FULL = {"episodes": 1000, "planner_episodes": 100, "seed": 0}
BEYOND_QUICK = {"episodes": 16, "planner_episodes": 0, "seed": 0,
                "policies": ["handcrafted", "pretrained"]}


def world_slug(world: str) -> str:
    return world.replace(" ", "-")


def _file_slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def parse_checkpoints(specs: list[str] | None, option: str = "--beyond-policy"
                      ) -> list[tuple[str, str]]:
    """``["LABEL=PATH", "PATH"]`` -> ``[(label, path)]``; a bare path is labelled by its
    run directory and file name (``RUN/seed0/best.ckpt`` -> ``RUN/seed0/best``)."""
    out = []
    for spec in specs or []:
        label, sep, path = spec.partition("=")
        if not sep:
            p = Path(spec)
            label, path = "/".join([*p.parent.parts[-2:], p.stem]), spec
        if not Path(path).is_file():
            raise ValueError(f"{option} {spec!r}: no checkpoint file {path!r}")
        if label in POLICIES or label in [lbl for lbl, _ in out]:
            raise ValueError(f"{option} {spec!r}: the label {label!r} is taken; "
                             "give another as LABEL=PATH")
        out.append((label, str(Path(path).resolve())))
    return out


def _params(options: dict[str, Any]):
    from reload.evaluate import parse_env_options
    from reload.sim.params import SimParams

    return SimParams().replace(**parse_env_options(options))


def _save_cell(r, f: Path) -> None:
    from reload.fileio import atomic_write

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, episode=r.episode, num_targets=r.num_targets,
                                budget=r.budget, episode_return=r.episode_return,
                                max_available=r.max_available, obs_count=r.obs_count,
                                final_entropy=r.final_entropy)

    f.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(f, write)


def load_cell(f: Path, policy: str, seed: int, options: dict[str, Any]):
    """A cell's per-episode results (``EpisodeResults``), read back from its file."""
    from reload.evaluate import EpisodeResults

    with np.load(f) as z:
        return EpisodeResults(policy=policy, seed=seed, params=_params(options),
                              **{k: z[k] for k in z.files})


def first_episodes(r, n: int):
    """The first ``n`` episodes of ``r`` (the same episodes as an ``n``-episode run)."""
    cut = {f.name: getattr(r, f.name)[:n] for f in dataclasses.fields(r)
           if isinstance(getattr(r, f.name), np.ndarray)}
    return dataclasses.replace(r, **cut)


def _cell_summary(s: dict) -> dict[str, Any]:
    keep = ("episodes", "mean", "std", "ci95", "mean_max_available", "pct_max", "pct_max_ci95")
    return {**{k: s[k] for k in keep},
            "by_num_targets": {m: {k: v[k] for k in ("episodes", "mean", "pct_max",
                                                       "pct_max_ci95")}
                               for m, v in s["by_num_targets"].items()}}


def cell_file(cache: Path, world: str, options: dict[str, Any], name: str, spec: str, n: int,
              seed: int) -> Path:
    """The cache file of one cell, named by all that decides its results: the world's
    options and the bytes of the files it reads (a scenario's, a detector's weights;
    :func:`reload.sim.inputs.world_files`), the policy (a shipped or checkpointed one
    by its bytes), the episodes, the seed and the version."""
    from reload import __version__
    from reload.evaluate.io import input_files
    from reload.policies.trained import pretrained_path

    if name == spec:  # a built-in policy; the shipped ones are known by their bytes
        policy = ([name, file_digest(pretrained_path(SHIPPED[name]))] if name in SHIPPED
                  else [name])
    else:
        policy = ["checkpoint", file_digest(Path(spec))]
    # the world's files (a scenario's, a detector's weights) by their bytes
    key = stage_hash({"world": options, "inputs": sorted(input_files(_params(options)).values()),
                      "policy": policy, "episodes": n, "seed": seed, "version": __version__})
    return cache / world_slug(world) / f"{_file_slug(name)}-{key}.npz"


def paired_cell(r, baseline) -> dict[str, Any]:
    """Policy results ``r`` against the baseline's on the same (first) episodes: the
    paired difference, its CI, wins, Wilcoxon's p, and the difference in points of max."""
    from reload.evaluate import paired_comparison

    c = paired_comparison(r, first_episodes(baseline, r.num_episodes))
    mx = float(np.mean(r.max_available))
    return {"episodes": c["episodes"], "mean_difference": c["mean_difference"],
            "ci95": c["ci95"], "a_wins": c["a_wins"], "wilcoxon_p": c["wilcoxon_p"],
            "pct_max_difference": c["pct_max_difference"],
            # the same episodes, so the same max available: the CI scales
            "pct_max_difference_ci95": [100 * c["ci95"][0] / mx, 100 * c["ci95"][1] / mx]}


def run_beyond(tmp: Path, cache: Path, cfg: dict[str, Any],
               checkpoints: list[tuple[str, str]]) -> dict[str, Any]:
    """Evaluate every policy in every world (cells already in ``cache`` are read back,
    not rerun), write ``beyond.json``, ``beyond.md`` and ``cells/`` into ``tmp``.
    ``cfg`` may give its own worlds (``world_options``: name -> options, in place of
    :data:`WORLDS`), episodes per policy (``policy_episodes``: name -> count) and the
    results' file name (``name``, default ``beyond``)."""
    from reload.evaluate import evaluate, summarize
    from reload.policies import get_policy

    seed = cfg["seed"]
    builtin = [p for p in cfg.get("policies", POLICIES)
               if p != "planner" or cfg["planner_episodes"] > 0]
    specs = {p: p for p in builtin} | dict(checkpoints)
    names = list(specs)
    worlds = dict(cfg.get("world_options") or {w: WORLDS[w] for w in cfg.get("worlds", WORLDS)})
    if BASELINE not in names:
        raise ValueError(f"beyond: the {BASELINE} policy is the baseline of the paired "
                         f"differences; policies {names} leave it out")
    cells: dict[str, dict[str, dict]] = {}
    paired: dict[str, dict[str, dict]] = {}
    wall: dict[str, dict[str, float]] = {}
    files: dict[tuple[str, str], Path] = {}
    n_cells, k = len(worlds) * len(names), 0
    for world in worlds:
        params = _params(worlds[world])
        results = {}
        for name in names:
            k += 1
            n = cfg.get("policy_episodes", {}).get(name) or (
                cfg["planner_episodes"] if name == "planner" else cfg["episodes"])
            f = cell_file(cache, world, worlds[world], name, specs[name], n, seed)
            head = f"  [beyond] {world}, {name} ({k}/{n_cells})"
            if f.is_file():
                say(f"{head}: done in an earlier run, read back")
                results[name] = load_cell(f, name, seed, worlds[world])
                files[world, name] = f
                continue
            pol = get_policy(specs[name])
            pol.name = name
            say(f"{head}: evaluating {n} episodes")
            t0 = time.perf_counter()
            with Heartbeat(lambda dt, head=head: f"{head}: still running, {dt:.0f} s"):
                r = evaluate(pol, n, seed, params)
            dt = time.perf_counter() - t0
            _save_cell(r, f)
            (f.with_suffix(".time")).write_text(f"{dt:.3f}\n")
            results[name] = r
            files[world, name] = f
            say(f"{head}: done in {dt:.1f} s, {summarize(r)['pct_max']:.2f}% of max")
        cells[world], paired[world], wall[world] = {}, {}, {}
        for name, r in results.items():
            cells[world][name] = _cell_summary(summarize(r))
            t = files[world, name].with_suffix(".time")
            wall[world][name] = float(t.read_text()) if t.is_file() else float("nan")
            if name == BASELINE:
                continue
            paired[world][name] = paired_cell(r, results[BASELINE])
    # (JSON files are written with sorted keys: the orders are lists)
    out = {"worlds": list(worlds), "world_options": worlds, "policies": names,
           "baseline": BASELINE, "seed": seed,
           "episodes": cfg["episodes"], "planner_episodes": cfg["planner_episodes"],
           "policy_episodes": {name: results[name].num_episodes for name in names},
           "checkpoints": dict(checkpoints), "cells": cells, "paired": paired,
           "wall_time_s": wall, "command": cfg.get("command")}
    from reload.fileio import atomic_write_json, atomic_write_text

    stem = cfg.get("name", "beyond")
    atomic_write_json(tmp / f"{stem}.json", out)
    atomic_write_text(tmp / f"{stem}.md", "\n".join(beyond_tables(out)) + "\n")
    for (world, name), f in files.items():
        dest = tmp / "cells" / world_slug(world) / f"{_file_slug(name)}.npz"
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(f, dest)
    return {"worlds": list(worlds), "policies": names, "episodes": cfg["episodes"],
            "planner_episodes": cfg["planner_episodes"]}


def _pct_cell(s: dict) -> str:
    lo, hi = s["pct_max_ci95"]
    return f"{s['pct_max']:.2f}% [{lo:.2f}, {hi:.2f}]"


def beyond_tables(res: dict[str, Any]) -> list[str]:
    """The markdown of the results (``beyond.json``): % of max per policy and world,
    the paired differences with the hand-crafted policy, % of max by number of
    targets, and the command that regenerates them."""
    command = res.get("command")
    worlds, names = res["worlds"], res["policies"]
    n, n_plan = res["episodes"], res["planner_episodes"]

    def label(name: str) -> str:  # the episodes it ran (policy_episodes: since 0.3.0)
        ep = res.get("policy_episodes", {}).get(name) or (n_plan if name == "planner" else n)
        extra = {"pretrained": "shipped ppo-set, trained on the plain world",
                 "pretrained-worlds": "shipped: pretrained fine-tuned in the plain world, "
                                      "with solid targets and with unknown targets"}.get(name)
        if name in res.get("checkpoints", {}):
            extra = "checkpoint"
        return f"{name} ({', '.join(x for x in (extra, f'{ep} episodes') if x)})"

    head = "| policy | " + " | ".join(worlds) + " |"
    rule = "| --- |" + " --- |" * len(worlds)
    planner = (f"The planner runs the first {n_plan} of the {n} episodes. " if n_plan else
               "The planner is left out (a quick run). ")
    lines = [f"Seed {res['seed']}, {n} episodes, the same ones for every policy in a world; "
             "% of max available (mean return / mean max available) with its 95% "
             f"percentile-bootstrap CI. {planner}"
             "World options (`reload evaluate -e`): " + "; ".join(
                 f"{w}: " + (", ".join(f"`{k}={str(v).lower()}`"
                                       for k, v in res["world_options"][w].items())
                             or "none") for w in worlds) + ".", ""]
    if command:
        lines += ["Regenerate it with", "", f"    {command}", ""]
    lines += ["**% of max available (95% CI)**", "", head, rule]
    best = {w: max(names, key=lambda p, w=w: res["cells"][w][p]["pct_max"]) for w in worlds}
    for name in names:
        cells = []
        for w in worlds:
            c = _pct_cell(res["cells"][w][name])
            cells.append(f"**{c}**" if best[w] == name else c)
        lines.append(f"| {label(name)} | " + " | ".join(cells) + " |")
    lines += ["", f"**Paired difference with the {res['baseline']} policy, percentage points of "
              "max available (95% CI; the share of episodes it does better in)**", "",
              head, rule]
    for name in names:
        if name == res["baseline"]:
            continue
        cells = []
        for w in worlds:
            p = res["paired"][w][name]
            lo, hi = p["pct_max_difference_ci95"]
            cells.append(f"{p['pct_max_difference']:+.2f} [{lo:+.2f}, {hi:+.2f}]; "
                         f"{100 * p['a_wins']:.0f}%")
        lines.append(f"| {label(name)} | " + " | ".join(cells) + " |")
    ms = sorted({m for w in worlds for p in names for m in res["cells"][w][p]["by_num_targets"]},
                key=int)
    lines += ["", "**By number of targets M: % of max available**", "",
              "| world | policy | " + " | ".join(f"M={m}" for m in ms) + " |",
              "| --- | --- |" + " --- |" * len(ms)]
    for w in worlds:
        for name in names:
            by = res["cells"][w][name]["by_num_targets"]
            lines.append(f"| {w} | {name} | " + " | ".join(
                f"{by[m]['pct_max']:.1f}%" if m in by else "-" for m in ms) + " |")
    return lines


def beyond_command(quick: bool, checkpoints: list[tuple[str, str]]) -> str:
    """The command that regenerates the beyond stage alone."""
    parts = ["reload reproduce"] + (["--quick"] if quick else []) + ["--out OUT --stage beyond"]
    parts += [f"--beyond-policy {label}={path}" for label, path in checkpoints]
    return " ".join(parts)


def beyond_stage(quick: bool, checkpoints: list[tuple[str, str]] | None = None,
                 cfg: dict[str, Any] | None = None) -> Stage:
    """The ``beyond`` stage: ``BEYOND_QUICK`` or ``BEYOND_FULL`` episodes (or ``cfg``),
    the built-in policies and the learned ``checkpoints`` (``[(label, path)]``)."""
    from reload.policies.trained import pretrained_path

    checkpoints = list(checkpoints or [])
    cfg = dict(cfg or (BEYOND_QUICK if quick else BEYOND_FULL))
    config = {"worlds": WORLDS, "policies": POLICIES, **cfg,
              **{name: file_digest(pretrained_path(v)) for name, v in SHIPPED.items()},
              # a checkpoint is known by its label and its bytes, not where it lies
              "checkpoints": [[label, file_digest(Path(p))] for label, p in checkpoints],
              "format": 1}
    command = beyond_command(quick, checkpoints)

    def run(tmp, deps, work):
        # work is OUT/work/beyond-<key>; the cells outlive any one key
        return run_beyond(tmp, work.parent.parent / "cache" / "beyond",
                          {**cfg, "command": command}, checkpoints)

    return Stage("beyond", config, [], run)


def read_beyond(stage_dir: Path) -> dict[str, Any] | None:
    f = stage_dir / "beyond.json"
    return json.loads(f.read_text()) if f.is_file() else None
