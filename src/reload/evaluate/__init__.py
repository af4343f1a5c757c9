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
#: the environment fields a policy may run differently from the ones asked for
#: (:meth:`reload.policies.base.Policy.params_override`), recorded per policy
RAN_FIELDS = ("observation", "action", "detector")


def policy_record(pol: Any, ran: SimParams) -> dict[str, Any]:
    """What ``evaluation.json`` records of one policy: the observation, action and
    detector it actually ran with (``ran``, after its ``params_override``) and, for a
    checkpoint, its path and content hash."""
    from reload import provenance

    rec: dict[str, Any] = {f: getattr(ran, f) for f in RAN_FIELDS}
    src = getattr(pol, "source", None) or getattr(getattr(pol, "trained", None), "source", None)
    if src is not None:
        rec["checkpoint"] = str(src)
        rec["checkpoint_sha256"] = provenance.sha256_file(src)
    return rec


def check_overrides(explicit: dict[str, Any], pols: Sequence[Any], ran: dict[str, SimParams]
                    ) -> None:
    """Refuse an explicitly asked-for observation or action that a policy would not run
    (a trained network acts only in the formats it was trained on): the results
    would be of another environment than the one asked for."""
    for pol in pols:
        for f in RAN_FIELDS:
            if f in explicit and getattr(ran[pol.name], f) != explicit[f]:
                raise ValueError(
                    f"policy {pol.name!r} runs {f} {getattr(ran[pol.name], f)!r}, not the "
                    f"{explicit[f]!r} asked for by -e {f}={explicit[f]} (it can act only in "
                    f"its own); drop -e {f} or evaluate a policy that runs {explicit[f]!r}")


def _identity(seed: int, episodes: int, params: SimParams,
              policies: dict[str, dict] | None = None) -> dict:
    from reload import provenance
    from reload.evaluate.io import input_files

    return {"seed": int(seed), "episodes": int(episodes), "params": params.to_dict(),
            **provenance.simulator(), "inputs": input_files(params),
            "policies": dict(policies or {})}


def _existing_identity(out: Path) -> dict | None:
    for name in (IDENTITY_FILE, "comparison.json"):
        f = out / name
        if f.is_file():
            try:
                d = json.loads(f.read_text())
            except (OSError, ValueError):
                return {"seed": "?", "episodes": "?", "params": None}
            return {"seed": d.get("seed"), "episodes": d.get("episodes"),
                    "params": d.get("params"), "inputs": d.get("inputs"),
                    "policies": d.get("policies"),
                    "sim_numerics": d.get("sim_numerics", 1)}  # numerics 1 wrote none
    return None


def _same_params(recorded: Any, params: SimParams) -> bool:
    """Whether recorded params (a dict; fields added since take their defaults) are
    ``params``."""
    from reload.sim.params import SimParams

    try:
        return SimParams.from_dict(recorded) == params
    except (TypeError, ValueError):
        return False


def _difference(old: dict, mine: dict, params: SimParams) -> str | None:
    """The first difference between a recorded evaluation and this one, in words."""
    from reload import provenance

    same_env = old["params"] is None or _same_params(old["params"], params)
    if old["seed"] != mine["seed"] or old["episodes"] != mine["episodes"] or not same_env:
        what = f"seed {old['seed']}, {old['episodes']} episodes"
        if not same_env:
            what += ", other environment options"
        return (f"another evaluation ({what}); this one is seed {mine['seed']}, "
                f"{mine['episodes']} episodes")
    if old.get("sim_numerics", 1) != mine["sim_numerics"]:  # the same episodes, other draws
        return (f"another evaluation (simulator numerics {old.get('sim_numerics', 1)}); "
                f"this one is numerics {mine['sim_numerics']}")
    if old.get("inputs") is not None:  # results written before inputs were recorded: unknown
        diff = provenance.input_difference(old["inputs"], mine["inputs"])
        if diff is not None:
            return f"another evaluation: {diff}"
    for name, rec in (old.get("policies") or {}).items():
        now = mine["policies"].get(name)
        if now is not None and now != rec:
            key = next(k for k in sorted(set(rec) | set(now)) if rec.get(k) != now.get(k))
            return (f"another evaluation of policy {name!r}: its {key} was "
                    f"{rec.get(key)!r}, now {now.get(key)!r}")
    return None


def _clear_results(out: Path) -> None:
    """Remove the evaluation results in ``out`` (``--overwrite``): its identity and
    comparison files and each policy's result directory, nothing else."""
    import shutil

    for name in (IDENTITY_FILE, "comparison.json"):
        (out / name).unlink(missing_ok=True)
    for d in out.iterdir():
        if d.is_dir() and (d / "summary.json").is_file() and (d / "episodes.csv").is_file():
            shutil.rmtree(d)


def claim_out_dir(out_dir: str | os.PathLike, seed: int, episodes: int,
                  params: SimParams, policies: dict[str, dict] | None = None,
                  overwrite: bool = False) -> None:
    """Refuse (:class:`OutDirMismatch`) an ``out_dir`` that holds the results of an
    evaluation with another seed, number of episodes, environment, content of an
    input file, or policy of the same name (another checkpoint, or one that ran
    another observation, action or detector); otherwise record this evaluation's
    identity in ``out_dir/evaluation.json``. The same evaluation again (or with
    other policies) may write into it: its results are the same episodes.
    ``overwrite`` removes the old results instead of refusing."""
    out = Path(out_dir)
    mine = _identity(seed, episodes, params, policies)
    old = _existing_identity(out)
    if old is not None:
        diff = _difference(old, mine, params)
        if diff is not None and not overwrite:
            raise OutDirMismatch(
                f"--out '{out}' already holds the results of {diff}. Results of two "
                f"evaluations are never mixed: pass a new --out, --overwrite, or delete "
                f"'{out}'")
        if diff is not None:
            _clear_results(out)
        else:
            mine["policies"] = {**(old.get("policies") or {}), **mine["policies"]}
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
    overwrite: bool = False,
) -> dict[str, Evaluation]:
    """Evaluate each policy on the same ``episodes`` seeded episodes; write
    ``out_dir/<policy>/`` for each if ``out_dir`` is given.

    An observation or action given in ``env_options`` that a policy would not run
    is refused (:func:`check_overrides`). With ``out_dir``, the run holds
    ``out_dir/.reload.lock`` (a second live writer gets
    :class:`reload.fileio.RunDirBusy`), refuses, with :class:`OutDirMismatch`, a
    directory holding another evaluation's results (see :func:`claim_out_dir`;
    ``overwrite`` replaces them) and records in ``evaluation.json`` the content
    hash of each input file and what each policy ran (:func:`policy_record`).
    ``batch_size`` defaults to :data:`reload.evaluate.harness.BATCH_SIZE`."""
    from reload.evaluate.harness import BATCH_SIZE
    from reload.evaluate.io import input_files
    from reload.sim.params import SimParams

    batch_size = BATCH_SIZE if batch_size is None else batch_size
    explicit = parse_env_options(env_options)
    params = SimParams().replace(**explicit)
    from reload.policies import get_policy

    pols = [get_policy(p) for p in policies]
    names = [p.name for p in pols]
    if len(set(names)) != len(names):
        raise ValueError(f"run_evaluation: policy names must be unique, got {names}")
    ran = {p.name: p.params_override(params) for p in pols}
    check_overrides(explicit, pols, ran)
    from reload.sim.scenarios import check_unchanged

    check_unchanged(input_files(params))
    if out_dir is None:
        return _run(pols, episodes, seed, params, None, progress, record_paths, batch_size)
    with lock_run_dir(out_dir):
        claim_out_dir(out_dir, seed, episodes, params,
                      {p.name: policy_record(p, ran[p.name]) for p in pols}, overwrite)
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
