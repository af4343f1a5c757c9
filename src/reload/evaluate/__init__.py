"""The evaluation harness, its metrics and reports.

>>> from reload.evaluate import run_evaluation
>>> out = run_evaluation(["handcrafted", "random"], episodes=1000, seed=0)
>>> out["handcrafted"].summary["pct_max"]   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reload.fileio import atomic_write_json, lock_run_dir

if TYPE_CHECKING:
    from reload.evaluate.harness import EpisodeResults
    from reload.sim.params import SimParams

# the harness and its metrics pull in JAX and SciPy: imported on first use (PEP 562),
# so that the command line's ``reload --help`` loads neither
_LAZY = {"EpisodeResults": "reload.evaluate.harness", "PolicyError": "reload.evaluate.harness",
         "evaluate": "reload.evaluate.harness", "load_results": "reload.evaluate.io",
         "save_results": "reload.evaluate.io", "paired_comparison": "reload.evaluate.metrics",
         "summarize": "reload.evaluate.metrics"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'reload.evaluate' has no attribute {name!r}")


@dataclasses.dataclass
class Evaluation:
    results: EpisodeResults
    summary: dict
    out_dir: str | None = None


def parse_env_options(options: Sequence[str] | dict[str, Any] | None) -> dict[str, Any]:
    """``["fov=45", "max_targets=3"]`` -> typed SimParams fields
    (:func:`reload.sim.params.parse_options`)."""
    from reload.sim.params import parse_options

    return parse_options(options)


class OutDirMismatch(ValueError):
    """``out_dir`` already holds the results of another evaluation (another seed,
    number of episodes or environment); results of two evaluations never mix."""


IDENTITY_FILE = "evaluation.json"


def _identity(seed: int, episodes: int, params: SimParams) -> dict:
    return {"seed": int(seed), "episodes": int(episodes), "params": params.to_dict()}


def _existing_identity(out: Path) -> dict | None:
    for name in (IDENTITY_FILE, "comparison.json"):
        f = out / name
        if f.is_file():
            try:
                d = json.loads(f.read_text())
            except (OSError, ValueError):
                return {"seed": "?", "episodes": "?", "params": None}
            return {"seed": d.get("seed"), "episodes": d.get("episodes"),
                    "params": d.get("params")}
    return None


def _same_params(recorded: Any, params: SimParams) -> bool:
    """Whether recorded params (a dict; fields added since take their defaults) are
    ``params``."""
    from reload.sim.params import SimParams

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
        same = old["seed"] == mine["seed"] and old["episodes"] == mine["episodes"] and same_env
        if not same:
            what = f"seed {old['seed']}, {old['episodes']} episodes"
            if not same_env:
                what += ", other environment options"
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
    batch_size: int | None = None,
) -> dict[str, Evaluation]:
    """Evaluate each policy on the same ``episodes`` seeded episodes; write
    ``out_dir/<policy>/`` for each if ``out_dir`` is given.

    With ``out_dir``, the run holds ``out_dir/.reload.lock`` (a second live writer
    gets :class:`reload.fileio.RunDirBusy`) and refuses, with
    :class:`OutDirMismatch`, a directory holding another evaluation's results
    (another seed, number of episodes or environment); see :func:`claim_out_dir`.
    ``batch_size`` defaults to :data:`reload.evaluate.harness.BATCH_SIZE`."""
    from reload.evaluate.harness import BATCH_SIZE
    from reload.sim.params import SimParams

    batch_size = BATCH_SIZE if batch_size is None else batch_size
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
    from reload.evaluate.harness import evaluate
    from reload.evaluate.io import save_results
    from reload.evaluate.metrics import summarize

    out: dict[str, Evaluation] = {}
    for pol in pols:
        cb, bar, stop = None, None, None
        if progress:
            from reload.progress import ProgressBar, heartbeat

            bar = ProgressBar(f"evaluate {pol.name}", episodes, "ep")
            stop = heartbeat(bar)
            # the first batch compiles the rollout; each later one only runs
            cb = lambda done, total, bar=bar: bar.update(done, "running")  # noqa: E731
        try:
            r = evaluate(pol, episodes, seed, params, batch_size=batch_size,
                         record_paths=record_paths, progress=cb)
        finally:
            if bar is not None:
                stop()
                bar.close()
        summ = summarize(r)
        d = None
        if out_dir is not None:
            d = str(save_results(r, os.path.join(out_dir, _safe(pol.name)), summ))
        out[pol.name] = Evaluation(r, summ, d)
    return out


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


__all__ = ["EpisodeResults", "Evaluation", "OutDirMismatch", "PolicyError", "claim_out_dir",
           "evaluate", "load_results", "paired_comparison", "parse_env_options",
           "run_evaluation", "save_results", "summarize"]
