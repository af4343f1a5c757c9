"""A sweep's results: the trial table (``trials.csv``, ``trials.md``), the plots,
``report.md`` and ``best.ckpt``, from Ray Tune's stored trial results.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import re
from pathlib import Path
from typing import Any

from reload.fileio import atomic_write, atomic_write_bytes, atomic_write_text
from reload.train.sweep.space import (
    ASHA_METRIC,
    METRIC,
    TIME_ATTR,
    Param,
    baseline_point,
    same_value,
)


@dataclasses.dataclass
class SweepResult:
    """What :func:`sweep` produced (all paths inside ``out_dir``)."""

    out_dir: Path
    best_checkpoint: Path | None
    best_trial: dict[str, Any] | None
    trials: list[dict[str, Any]]
    report: Path
    wall_time_s: float


def _trial_id_of(name: str) -> str:
    """A trial's id from its Tune directory's name, ``<trainable>_<id>_<N>_<params>``
    (Tune's ids are 8 hex digits), for a trial that reported nothing: the id names its
    run directory (``runs/<id>``), which the resumed sweep keeps only for the table's
    trials."""
    found = re.match(r".*?_([0-9a-f]{8})_\d+(_|$)", name)
    return found.group(1) if found else name


def trial_rows(grid, params: dict[str, Param], max_t: int) -> list[dict[str, Any]]:
    """One row per trial of a Ray Tune ``ResultGrid``: its config, best and last
    evaluation, steps, wall time and status."""
    rows = []
    for r in grid:
        m = r.metrics or {}
        cfg = r.config or {}
        trial_id = m.get("trial_id") or _trial_id_of(Path(r.path).name)
        run_dir = Path(m["run_dir"]) if m.get("run_dir") else None
        best = m.get(METRIC)
        df = r.metrics_dataframe
        if df is not None and METRIC in df and len(df):
            best = float(df[METRIC].max())
        steps = int(m.get(TIME_ATTR, 0) or 0)
        if r.error is not None:
            status = "error"
        elif run_dir is not None and (run_dir / "result.json").is_file():
            status = "completed"
        elif steps >= max_t:
            status = "completed"
        else:
            status = "stopped early (ASHA)"
        # Tune names a trial's directory <trainable>_<id>_<N>_<params>: N is its creation order
        order = re.search(rf"{re.escape(str(trial_id))}_(\d+)", Path(r.path).name)
        row = {"trial": trial_id, "_order": int(order.group(1)) if order else 10**9}
        for key, p in params.items():
            row[key] = p.to_value(cfg[key]) if key in cfg else None
        row.update(best_return=None if best is None else float(best),
                   last_return=m.get(ASHA_METRIC), steps=steps,
                   wall_s=float(m.get("time_total_s") or 0.0), status=status,
                   node=m.get("node", ""),
                   run_dir=str(run_dir) if run_dir else "")
        rows.append(row)
    rows.sort(key=lambda r: (r["_order"], r["trial"]))
    for i, row in enumerate(rows):
        row["index"] = i
        del row["_order"]
    return rows


def _best_ckpt_of(run_dir: Path) -> Path | None:
    """The run's best.ckpt, or (a trial stopped before its end) its seeds' best."""
    if (run_dir / "best.ckpt").is_file():
        return run_dir / "best.ckpt"
    from reload.ckpt import CheckpointError, read_file

    best = None
    for p in sorted(run_dir.glob("seed*/best.ckpt")):
        try:
            meta, _ = read_file(p)
        except CheckpointError:
            continue
        r = float(meta.get("best_eval_return", meta.get("eval_return", -math.inf)))
        if best is None or r > best[0]:
            best = (r, p)
    return None if best is None else best[1]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1 else f"{v:.1f}"
    return "-" if v is None else str(v)


def write_results(out: Path, rows: list[dict[str, Any]], params: dict[str, Param], *,
                  algo: str, timesteps: int, seeds: int, base: dict[str, Any],
                  wall: float, steps: int | None = None) -> SweepResult:
    """``trials.csv``, ``trials.md``, ``returns.png``, ``importance.png``, ``report.md``
    and ``best.ckpt`` (atomically copied from the best trial's run). ``steps`` is what
    a full trial trains per seed (``timesteps`` rounded up to whole chunks; default
    ``timesteps``): the report states it, and ``timesteps`` where it differs."""
    steps = timesteps if steps is None else steps
    keys = list(params)
    cols = ["index", "trial", *keys, "best_return", "last_return", "steps", "wall_s", "status",
            "node"]
    point = baseline_point(params, base)
    for row in rows:
        row["baseline"] = point is not None and all(
            same_value(row[k], params[k].to_value(point[k])) for k in keys)

    def write_csv(tmp: str) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=[*cols, "baseline", "run_dir"])
            w.writeheader()
            for row in rows:
                w.writerow({k: json.dumps(row[k]) if isinstance(row[k], (list, dict))
                            else row[k] for k in [*cols, "baseline", "run_dir"]})

    atomic_write(out / "trials.csv", write_csv)
    md = io.StringIO()
    md.write("| " + " | ".join(cols) + " |\n|" + " --- |" * len(cols) + "\n")
    for row in rows:
        cells = [_fmt(row[c]) for c in cols]
        if row["baseline"]:
            cells[1] += " (base config)"
        md.write("| " + " | ".join(cells) + " |\n")
    table = md.getvalue()
    atomic_write_text(out / "trials.md", table)

    scored = [r for r in rows if r["best_return"] is not None and math.isfinite(r["best_return"])]
    best = max(scored, key=lambda r: r["best_return"]) if scored else None
    base_row = next((r for r in rows if r["baseline"]), None)
    best_ckpt = None
    if best is not None and best["run_dir"]:
        src = _best_ckpt_of(Path(best["run_dir"]))
        if src is not None:
            best_ckpt = atomic_write_bytes(out / "best.ckpt", src.read_bytes())
    importances, why = param_importances(rows, params)
    _plot_returns(out / "returns.png", rows)
    _plot_importance(out / "importance.png", importances, why)

    lines = _report_lines(out, rows, params, algo=algo, timesteps=timesteps, steps=steps,
                          seeds=seeds, base=base, wall=wall, table=table, best=best,
                          base_row=base_row, importances=importances, why=why)
    report = atomic_write_text(out / "report.md", "\n".join(lines))
    return SweepResult(out_dir=out, best_checkpoint=best_ckpt, best_trial=best, trials=rows,
                       report=report, wall_time_s=wall)


def _report_lines(out: Path, rows: list[dict[str, Any]], params: dict[str, Param], *, algo: str,
                  timesteps: int, steps: int, seeds: int, base: dict[str, Any], wall: float,
                  table: str, best: dict[str, Any] | None, base_row: dict[str, Any] | None,
                  importances: dict[str, float], why: str) -> list[str]:
    """The lines of ``report.md``."""
    keys = list(params)
    lines = [f"# Sweep report: {algo}", "",
             f"{len(rows)} trials, {steps:,} env steps per seed x {seeds} seed(s) each"
             + (f" (--timesteps {timesteps:,} rounded up to whole chunks of "
                f"{base['train']['chunk_steps']:,}, train.chunk_steps)" if steps != timesteps
                else "") + "; "
             f"Optuna search maximising the best training evaluation (mean over seeds of "
             f"{base['train']['eval_episodes']} episodes), ASHA early stopping on the latest "
             f"one. Statuses: " + ", ".join(
                 f"{n} {s}" for s, n in sorted(_count(r['status'] for r in rows).items()))
             + (f". Wall time of this invocation: {wall:.0f} s." if wall else "."), ""]
    if best is not None:
        lines += [f"**Best trial** {best['trial']}: best return {best['best_return']:.1f} at "
                  f"{best['steps']:,} steps ({best['status']}); "
                  + ", ".join(f"`{k}` = {_fmt(best[k])}" for k in keys) + ".",
                  f"Its best checkpoint is `best.ckpt` (`reload evaluate -p {out / 'best.ckpt'}`).",
                  ""]
    if base_row is not None and best is not None and base_row is best:
        lines += ["**Base config** (the packaged one unless --config): it is the best trial; "
                  "no searched config beat it under the same budget.", ""]
    elif base_row is not None and best is not None:
        d = (best["best_return"] or 0) - (base_row["best_return"] or 0)
        lines += [f"**Base config** (the packaged one unless --config; trial "
                  f"{base_row['trial']}, same budget): best return "
                  f"{_fmt(base_row['best_return'])} ({base_row['status']}); the best trial is "
                  f"{d:+.1f} {'better' if d > 0 else 'not better' if d < 0 else 'level'}.", ""]
    lines += ["## Trials", "", table, "", "## Return per trial", "", "![returns](returns.png)",
              "", "## Parameter importances", ""]
    if importances:
        lines += [f"Optuna's `get_param_importances` ({why}) on a study rebuilt from the "
                  "trials' best returns:", ""]
        lines += [f"- `{k}`: {v:.3f}" for k, v in importances.items()]
    else:
        lines += [f"Not computed: {why}."]
    lines += ["", "![importance](importance.png)", ""]
    return lines


def _count(items) -> dict[str, int]:
    out: dict[str, int] = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return out


def param_importances(rows: list[dict[str, Any]], params: dict[str, Param]
                      ) -> tuple[dict[str, float], str]:
    """Optuna's parameter importances on a study rebuilt from the trials' best returns,
    and the evaluator used (fANOVA with scikit-learn, else PED-ANOVA); empty, with the
    reason, when too few trials were scored."""
    import optuna

    scored = [r for r in rows if r["best_return"] is not None and math.isfinite(r["best_return"])]
    if len(scored) < 2:
        return {}, f"{len(scored)} scored trial(s); at least 2 are needed"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize")
    dists = {k: p.optuna_distribution() for k, p in params.items()}
    for r in scored:
        searched = {k: params[k].to_searched(r[k]) for k in params}
        study.add_trial(optuna.trial.create_trial(params=searched, distributions=dists,
                                                  value=float(r["best_return"])))
    oi = optuna.importance
    try:
        try:  # fANOVA, Optuna's default, needs scikit-learn; PedANOVA does not
            imp, how = oi.get_param_importances(study, evaluator=oi.FanovaImportanceEvaluator(
                seed=0)), "fANOVA"
        except ImportError:
            imp, how = oi.get_param_importances(
                study, evaluator=oi.PedAnovaImportanceEvaluator()), "PED-ANOVA"
    except Exception as e:  # e.g. every trial scored the same
        return {}, f"optuna could not compute them ({type(e).__name__}: {e})"
    return {k: float(v) for k, v in imp.items()}, how


def _plot_returns(path: Path, rows: list[dict[str, Any]]) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    colors = {"completed": "tab:blue", "stopped early (ASHA)": "tab:orange", "error": "tab:red"}
    running = -math.inf
    xs, ys = [], []
    for r in rows:
        b = r["best_return"]
        if b is None or not math.isfinite(b):
            continue
        ax.scatter(r["index"], b, color=colors.get(r["status"], "gray"), zorder=3,
                   marker="*" if r["baseline"] else "o", s=120 if r["baseline"] else 36)
        running = max(running, b)
        xs.append(r["index"])
        ys.append(running)
    if xs:
        ax.step(xs, ys, where="post", color="black", lw=1, label="best so far")
    for s, c in colors.items():
        ax.scatter([], [], color=c, label=s)
    if any(r["baseline"] for r in rows):
        ax.scatter([], [], color="gray", marker="*", s=120,
                   label="base (packaged) config, dashed")
    base = next((r for r in rows if r["baseline"] and r["best_return"] is not None), None)
    if base is not None:
        ax.axhline(base["best_return"], color="gray", ls="--", lw=1)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial (in the order Ray created them)")
    ax.set_ylabel("best training evaluation (mean over seeds)")
    ax.set_title("Return per trial")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")


def _plot_importance(path: Path, importances: dict[str, float], why: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.5), dpi=110)
    ax = fig.add_subplot()
    if importances:
        names = list(importances)[::-1]
        ax.barh(names, [importances[n] for n in names], color="tab:blue")
        ax.set_xlabel(f"importance (Optuna {why}, sums to 1)")
    else:
        ax.text(0.5, 0.5, f"not computed: {why}", ha="center", va="center", wrap=True)
        ax.set_axis_off()
    ax.set_title("Parameter importances")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")
