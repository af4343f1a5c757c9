"""The evaluation harness, its metrics and reports.

>>> from reload.evaluate import run_evaluation
>>> out = run_evaluation(["handcrafted", "random"], episodes=1000, seed=0)
>>> out["handcrafted"].summary["pct_max"]   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from reload import provenance
from reload.evaluate.harness import BATCH_SIZE, EpisodeResults, PolicyError, evaluate
from reload.evaluate.io import load_results, save_results
from reload.evaluate.metrics import paired_comparison, summarize
from reload.fileio import atomic_write_json, lock_run_dir
from reload.sim.params import SimParams, parse_options


@dataclasses.dataclass
class Evaluation:
    results: EpisodeResults
    summary: dict
    out_dir: str | None = None


def parse_env_options(options: Sequence[str] | dict[str, Any] | None) -> dict[str, Any]:
    """``["fov=45", "max_targets=3"]`` -> typed SimParams fields
    (:func:`reload.sim.params.parse_options`)."""
    return parse_options(options)


class OutDirMismatch(ValueError):
    """``out_dir`` already holds the results of another evaluation (another seed,
    number of episodes or environment); results of two evaluations never mix."""


IDENTITY_FILE = "evaluation.json"


def _identity(seed: int, episodes: int, params: SimParams) -> dict:
    return {"seed": int(seed), "episodes": int(episodes), "params": params.to_dict(),
            **provenance.simulator()}


def _existing_identity(out: Path) -> dict | None:
    for name in (IDENTITY_FILE, "comparison.json"):
        f = out / name
        if f.is_file():
            try:
                d = json.loads(f.read_text())
            except (OSError, ValueError):
                return {"seed": "?", "episodes": "?", "params": None}
            return {"seed": d.get("seed"), "episodes": d.get("episodes"),
                    "params": d.get("params"),
                    "sim_numerics": d.get("sim_numerics", 1)}  # numerics 1 wrote none
    return None


def _same_params(recorded: Any, params: SimParams) -> bool:
    """Whether recorded params (a dict; fields added since take their defaults) are
    ``params``."""
    try:
        return SimParams.from_dict(recorded) == params
    except (TypeError, ValueError):
        return False


def claim_out_dir(out_dir: str | os.PathLike, seed: int, episodes: int,
                  params: SimParams) -> None:
    """Refuse (:class:`OutDirMismatch`) an ``out_dir`` that holds the results of an
    evaluation with another seed, number of episodes or environment; otherwise
    record this evaluation's identity in ``out_dir/evaluation.json``. The same
    evaluation again (or with other policies) may write into it: its results are
    the same episodes."""
    out = Path(out_dir)
    mine = _identity(seed, episodes, params)
    old = _existing_identity(out)
    if old is not None:
        same_env = old["params"] is None or _same_params(old["params"], params)
        same_numerics = old.get("sim_numerics", 1) == mine["sim_numerics"]
        same = (old["seed"] == mine["seed"] and old["episodes"] == mine["episodes"]
                and same_env and same_numerics)
        if not same:
            what = f"seed {old['seed']}, {old['episodes']} episodes"
            if not same_env:
                what += ", other environment options"
            if not same_numerics:  # the same episodes, other random draws and floats
                what += f", simulator numerics {old.get('sim_numerics', 1)}"
            raise OutDirMismatch(
                f"--out '{out}' already holds the results of another evaluation ({what}); "
                f"this one is seed {seed}, {episodes} episodes. Results of two "
                f"evaluations are never mixed: pass a new --out or delete '{out}'")
    atomic_write_json(out / IDENTITY_FILE, mine)


def run_evaluation(
    policies: Sequence[Any],
    episodes: int = 1000,
    seed: int = 0,
    env_options: Sequence[str] | dict[str, Any] | None = None,
    out_dir: str | os.PathLike | None = None,
    progress: bool = False,
    record_paths: int = 0,
    batch_size: int = BATCH_SIZE,
) -> dict[str, Evaluation]:
    """Evaluate each policy on the same ``episodes`` seeded episodes; write
    ``out_dir/<policy>/`` for each if ``out_dir`` is given.

    With ``out_dir``, the run holds ``out_dir/.reload.lock`` (a second live writer
    gets :class:`reload.fileio.RunDirBusy`) and refuses, with
    :class:`OutDirMismatch`, a directory holding another evaluation's results
    (another seed, number of episodes or environment); see :func:`claim_out_dir`."""
    params = SimParams().replace(**parse_env_options(env_options))
    from reload.policies import get_policy

    pols = [get_policy(p) for p in policies]
    names = [p.name for p in pols]
    if len(set(names)) != len(names):
        raise ValueError(f"run_evaluation: policy names must be unique, got {names}")
    if out_dir is None:
        return _run(pols, episodes, seed, params, None, progress, record_paths, batch_size)
    with lock_run_dir(out_dir):
        claim_out_dir(out_dir, seed, episodes, params)
        return _run(pols, episodes, seed, params, out_dir, progress, record_paths,
                    batch_size)


def _run(pols, episodes, seed, params, out_dir, progress, record_paths, batch_size):
    out: dict[str, Evaluation] = {}
    bar = None
    if progress:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        bar = Progress("[progress.description]{task.description}", BarColumn(),
                       MofNCompleteColumn(), TimeRemainingColumn(), transient=False)
        bar.start()
    try:
        for pol in pols:
            cb = None
            if bar is not None:
                task = bar.add_task(f"evaluate {pol.name}", total=episodes)
                cb = lambda done, total, task=task: bar.update(task, completed=done)  # noqa: E731
            r = evaluate(pol, episodes, seed, params, batch_size=batch_size,
                         record_paths=record_paths, progress=cb)
            summ = summarize(r)
            d = None
            if out_dir is not None:
                d = str(save_results(r, os.path.join(out_dir, _safe(pol.name)), summ))
            out[pol.name] = Evaluation(r, summ, d)
    finally:
        if bar is not None:
            bar.stop()
    return out


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


__all__ = ["EpisodeResults", "Evaluation", "OutDirMismatch", "PolicyError", "claim_out_dir",
           "evaluate", "load_results", "paired_comparison", "parse_env_options",
           "run_evaluation", "save_results", "summarize"]
