"""Finding saved results on disk for the figures: every ``episodes.csv``,
``curves.csv`` and ``paths.npz`` below a results directory (:func:`find_results`),
and which recorded paths to draw first (:func:`pick_path_set`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from reload.sim.params import SimParams


class ResultSet(NamedTuple):
    """What :func:`find_results` found: every episode row and training-curve row (or
    None where there were none), and one dict per ``paths.npz``: its arrays, plus
    ``source`` (its directory relative to the results directory), ``policy``,
    ``rows`` (the directory's ``episodes.csv`` rows by episode index, or None) and
    ``params`` (the :class:`~reload.sim.params.SimParams` its ``summary.json``
    records, or None)."""

    episodes: pd.DataFrame | None
    curves: pd.DataFrame | None
    path_sets: list[dict]


def require_columns(df: pd.DataFrame, cols: Sequence[str], what: str) -> None:
    """Raise ``ValueError`` naming ``what`` and the columns of ``cols`` that ``df`` lacks."""
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"{what}: missing column(s) {missing}; have {list(df.columns)}")
    if len(df) == 0:
        raise ValueError(f"{what}: no rows")


def _rel(p: Path, root: Path) -> str:
    r = str(p.parent.relative_to(root))
    return "" if r == "." else r


def find_results(results_dir) -> ResultSet:
    """Every ``episodes.csv``, ``curves.csv`` and ``paths.npz`` below ``results_dir``
    (outside hidden directories). A policy that appears in several directories is
    labelled ``policy (dir)``."""
    root = Path(results_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"plot: results directory {str(root)!r} does not exist")

    def find(name):
        # hidden directories (".stage.tmp", ".git") hold unfinished or foreign files
        return [f for f in sorted(root.rglob(name))
                if not any(part.startswith(".") for part in f.relative_to(root).parts)]

    eps = []
    for f in find("episodes.csv"):
        d = pd.read_csv(f)
        require_columns(d, ["policy", "num_targets", "budget", "return", "max_available"], str(f))
        d["source"] = _rel(f, root)
        eps.append(d)
    episodes = None
    if eps:
        episodes = pd.concat(eps, ignore_index=True)
        dup = episodes.groupby("policy")["source"].nunique()
        for pol in dup[dup > 1].index:
            sel = episodes["policy"] == pol
            episodes.loc[sel, "policy"] = pol + " (" + episodes.loc[sel, "source"] + ")"
    cur = []
    for f in find("curves.csv"):
        d = pd.read_csv(f)
        require_columns(d, ["algo", "seed", "step", "eval_return"], str(f))
        d["run"] = _rel(f, root)
        cur.append(d)
    curves = pd.concat(cur, ignore_index=True) if cur else None
    path_sets = []
    for f in find("paths.npz"):
        with np.load(f) as z:
            item = {k: z[k] for k in z.files}
        src = _rel(f, root)
        item["source"] = src
        pol = Path(src).name or "policy"
        table = None
        if episodes is not None:
            rows = episodes[episodes["source"] == src]
            if len(rows):
                pol = str(rows["policy"].iloc[0])
                if "episode" in rows.columns:
                    table = rows.set_index("episode")
        item["policy"] = pol
        item["rows"] = table  # the directory's episodes.csv rows, by episode index
        item["params"] = _summary_params(f.parent / "summary.json")
        path_sets.append(item)
    return ResultSet(episodes, curves, path_sets)


def _summary_params(path: Path) -> SimParams | None:
    """The env params recorded in an evaluation's summary.json, if readable."""
    try:
        return SimParams.from_dict(json.loads(path.read_text())["params"])
    except (OSError, KeyError, TypeError, ValueError):
        return None


def pick_path_set(path_sets: list[dict]) -> list[dict]:
    """Path sets in order of preference: the thesis's policy (SAC / pretrained), other
    SAC variants, other learned policies, then planner, oracle, hand-crafted, random."""
    def rank(item):
        base = str(item["policy"]).lower().split(" ")[0]
        order = {"sac": 0, "pretrained": 0, "reload": 0, "planner": 3, "oracle": 4,
                 "handcrafted": 5, "random": 6}
        if base in order:
            return order[base]
        return 1 if base.startswith("sac") and "abs" not in base else 2

    return sorted(path_sets, key=rank)
