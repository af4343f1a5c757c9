"""The thesis's figures (chapters 4 and 5), drawn from our own saved results.

Every ``fig_*`` function takes pandas DataFrames in the shared result formats
(``episodes.csv``: ``policy, episode, num_targets, budget, return,
max_available, obs_count_0.., final_entropy_0..``; ``curves.csv``: ``algo, seed,
step, eval_return, observation, backend``) or NumPy path arrays (``paths.npz``),
writes ``OUT.png`` and ``OUT.pdf`` (atomically) and returns the PNG's path.

=======  ===========================================  ==============================
figure   what                                         input
=======  ===========================================  ==============================
4.3      mean detector confidence per class             a simulated episode
5.1      training curve: mean and band over seeds       curves.csv
5.2      policy comparison, max available marked        episodes.csv
5.3/5.4  a finished episode's path (3 / 2 targets)      paths.npz
5.5      return by number of targets, per policy        episodes.csv
5.6      fraction of the episode looking at a target    episodes.csv
5.7      share of observations per target               episodes.csv
5.8      algorithm comparison curves                    curves.csv (>= 2 algos)
5.9      relative vs absolute observation ablation      curves.csv (both kinds)
=======  ===========================================  ==============================

:func:`plot_all` draws every figure the results below a directory allow (found by
:func:`reload.render.results.find_results`) and says which it skipped and why.
The object-oriented Matplotlib API (``Figure``) is used, not pyplot, so nothing
depends on a display or global state.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrow, Polygon, Rectangle
from matplotlib.ticker import EngFormatter

from reload.fileio import atomic_write
from reload.render.results import find_results, pick_path_set, require_columns
from reload.sim.params import SimParams

FIGURES = {
    "fig4_3": "fig4_3_confidence_histogram",
    "fig5_1": "fig5_1_training_curves",
    "fig5_2": "fig5_2_policy_comparison",
    "fig5_3": "fig5_3_episode_path_3_targets",
    "fig5_4": "fig5_4_episode_path_2_targets",
    "fig5_5": "fig5_5_return_by_num_targets",
    "fig5_6": "fig5_6_fraction_looking",
    "fig5_7": "fig5_7_observation_share",
    "fig5_8": "fig5_8_algorithm_comparison",
    "fig5_9": "fig5_9_observation_ablation",
}

# Fixed colours for the policies and algorithms we know; others cycle below.
_KNOWN_COLORS = {
    "random": "#8c8c8c", "handcrafted": "#e69f00", "planner": "#009e73", "oracle": "#cc79a7",
    "sac": "#0072b2", "pretrained": "#0072b2", "ppo": "#d55e00", "dqn": "#56b4e9",
    "relative": "#0072b2", "absolute": "#d55e00",
}
_CYCLE = ["#0072b2", "#d55e00", "#009e73", "#cc79a7", "#56b4e9", "#f0e442", "#000000"]
_ORDER = ["random", "handcrafted", "planner", "oracle", "pretrained", "sac", "ppo", "dqn"]
_DISPLAY = {"sac": "SAC", "ppo": "PPO", "dqn": "DQN", "handcrafted": "hand-crafted"}

_RC = {"font.size": 11, "axes.titlesize": 12, "axes.labelsize": 11, "legend.fontsize": 10,
       "xtick.labelsize": 10, "ytick.labelsize": 10}


def _label(name: str, labels: dict[str, str] | None = None) -> str:
    """Display name: "sac" -> "SAC", "sac-absolute" -> "SAC-absolute", ...; ``labels``
    overrides it by name (e.g. ``untrained_labels``)."""
    name = str(name)
    if labels and name in labels:
        return labels[name]
    head, sep, rest = name.partition("-")
    if name.lower() in _DISPLAY:
        return _DISPLAY[name.lower()]
    if sep and head.lower() in _DISPLAY:
        return _DISPLAY[head.lower()] + sep + rest
    return name


def _colors(names: Sequence[str]) -> dict[str, str]:
    out, i = {}, 0
    for n in names:
        base = str(n).lower().split(" ")[0]
        if base in _KNOWN_COLORS and _KNOWN_COLORS[base] not in out.values():
            out[n] = _KNOWN_COLORS[base]
        else:
            while _CYCLE[i % len(_CYCLE)] in out.values() and i < 3 * len(_CYCLE):
                i += 1
            out[n] = _CYCLE[i % len(_CYCLE)]
            i += 1
    return out


def _ordered(names) -> list[str]:
    names = list(dict.fromkeys(str(n) for n in names))

    def key(n):
        base = n.lower().split(" ")[0]
        return (_ORDER.index(base) if base in _ORDER else len(_ORDER), n)

    return sorted(names, key=key)


def _new_figure(w: float = 7.5, h: float = 4.6) -> Figure:
    import matplotlib

    with matplotlib.rc_context(_RC):
        fig = Figure(figsize=(w, h), dpi=150, layout="constrained")
    return fig


def _save(fig: Figure, out: str | os.PathLike) -> Path:
    """Write ``out.png`` and ``out.pdf`` atomically; return the PNG path."""
    out = Path(out)
    if out.suffix.lower() in (".png", ".pdf"):
        out = out.with_suffix("")
    out.parent.mkdir(parents=True, exist_ok=True)
    for ext in (".png", ".pdf"):
        atomic_write(out.with_suffix(ext), lambda tmp, ext=ext: fig.savefig(tmp, format=ext[1:]),
                     suffix=ext)
    return out.with_suffix(".png")


def _obs_cols(df: pd.DataFrame) -> list[str]:
    cols = sorted((c for c in df.columns if c.startswith("obs_count_")),
                  key=lambda c: int(c.rsplit("_", 1)[1]))
    if not cols:
        raise ValueError("episodes table: no obs_count_<i> columns")
    return cols


# ---------------------------------------------------------------------------
# training curves (5.1, 5.8, 5.9)
# ---------------------------------------------------------------------------
def _run_ids(df: pd.DataFrame) -> pd.Series:
    run = df["run"].astype(str) if "run" in df.columns else pd.Series("", index=df.index)
    return run + "/" + df["seed"].astype(str)


def curve_band(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(steps, mean, std, number of seeds) of the runs in ``df`` (one algorithm and
    observation type), on a common step grid: the union of the logged steps up to
    the shortest run's last step, each run linearly interpolated onto it."""
    runs = [g.sort_values("step") for _, g in df.groupby(_run_ids(df), sort=True)]
    last = min(float(g["step"].max()) for g in runs)
    grid = np.unique(np.concatenate([g["step"].to_numpy(float) for g in runs]))
    grid = grid[grid <= last]
    ys = np.stack([np.interp(grid, g["step"].to_numpy(float), g["eval_return"].to_numpy(float))
                   for g in runs])
    std = ys.std(axis=0, ddof=1) if len(runs) > 1 else np.zeros_like(grid)
    return grid, ys.mean(axis=0), std, len(runs)


def _draw_curves(ax, groups: dict[str, pd.DataFrame], colors: dict[str, str],
                 seeds_faint: bool, labels: dict[str, str] | None = None) -> None:
    for name, df in groups.items():
        x, mean, std, n = curve_band(df)
        c = colors[name]
        if seeds_faint and n > 1:
            for _, g in df.groupby(_run_ids(df)):
                g = g.sort_values("step")
                ax.plot(g["step"], g["eval_return"], color=c, lw=0.7, alpha=0.35)
        lab = f"{_label(name, labels)} ({n} seed{'s' if n > 1 else ''})"
        # a short run's few evaluations are marked, so they read as points, not a trend
        ax.plot(x, mean, color=c, lw=2.0, label=lab, marker="o" if len(x) <= 5 else None)
        if n > 1:
            ax.fill_between(x, mean - std, mean + std, color=c, alpha=0.2, lw=0)
        i = int(np.argmax(mean))
        ax.plot([x[i]], [mean[i]], "o", color=c, ms=5)
        ax.annotate(f"best {mean[i]:.0f}", (x[i], mean[i]), textcoords="offset points",
                    xytext=(4, 6), color=c, fontsize=9)


SHORT_RUN_EVALUATIONS = 3  # at most this many evaluations per run: a short run, said so


def short_run_note(df: pd.DataFrame) -> str | None:
    """The note drawn on a training figure whose runs were evaluated only a few times
    (``reload reproduce --quick``), or None."""
    keys = [df[c].astype(str) for c in ("algo", "observation") if c in df.columns]
    counts = df.groupby([*keys, _run_ids(df)])["step"].nunique()
    n = int(counts.min())
    if n > SHORT_RUN_EVALUATIONS:
        return None
    what = "a short run:" if counts.max() == n else "short runs: as few as"
    return (f"{what} {n} evaluation{'s' if n > 1 else ''} per seed, up to "
            f"{int(df['step'].max()):,} steps (e.g. reload reproduce --quick): "
            "not a learning curve")


def _curve_axes(ax, max_available: float | None, note: str | None = None) -> None:
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean evaluation return per episode")
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    top = float(ax.dataLim.ymax) if np.isfinite(ax.dataLim.ymax) else None
    if max_available is not None and top is not None and top < max_available / 3:
        # far above every curve: a line there would squash them into the bottom
        ax.text(0.99, 0.90, f"mean max available {max_available:.0f} (off this scale)",
                transform=ax.transAxes, fontsize=9, ha="right", va="top")
        ax.set_ylim(0, top * 1.3)
    elif max_available is not None:
        ax.axhline(max_available, color="k", ls="--", lw=1)
        ax.annotate(f"mean max available {max_available:.0f}", (0.99, max_available),
                    xycoords=("axes fraction", "data"), textcoords="offset points",
                    xytext=(0, 3), fontsize=9, ha="right")
    if note is not None:  # above the title, where the layout makes room for it
        ax.figure.suptitle(note, fontsize=9, color="0.3")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, frameon=False)
    ax.text(0.01, 0.99, "line: mean over seeds; band: ±1 s.d.", transform=ax.transAxes,
            va="top", fontsize=9, color="0.3")


def _prepare_curves(curves: pd.DataFrame) -> pd.DataFrame:
    require_columns(curves, ["algo", "seed", "step", "eval_return"], "curves table")
    df = curves.copy()
    df["algo"] = df["algo"].astype(str).str.lower()
    if "observation" not in df.columns:
        df["observation"] = "relative"
    df["observation"] = df["observation"].fillna("relative").astype(str).str.lower()
    return df


def untrained_labels(curves: pd.DataFrame | None) -> dict[str, str]:
    """``{policy: label}`` for the trained policies whose best checkpoint is the
    untrained network: no later evaluation (over every seed) beat the first one, so
    the checkpoint evaluated is the one of the first step, as the report says. The
    policy of a run is its algorithm (``sac``) with ``-absolute`` for absolute
    observations, as the reproduce pipeline names them."""
    if curves is None:
        return {}
    df = _prepare_curves(curves)
    out = {}
    for (algo, obs), g in df.groupby(["algo", "observation"]):
        first = g["step"].min()
        if g["step"].nunique() > 1 and g.loc[g["step"] == first, "eval_return"].max() \
                >= g["eval_return"].max():
            name = algo if obs == "relative" else f"{algo}-{obs}"
            out[name] = f"{_label(name)} (untrained)"
    return out


#: the algorithm of the thesis's figs. 5.1 and 5.9 (its SAC): those figures draw it when
#: the curves hold it. A fact of the thesis's figures, read against the ``algo`` column of
#: recorded curves (data), not a branch on an algorithm part
THESIS_ALGO = "sac"


def _thesis_algo_or_first(algos: Sequence[str]) -> str:
    return THESIS_ALGO if THESIS_ALGO in algos else algos[0]


def main_algo(curves: pd.DataFrame) -> str:
    """The algorithm of fig. 5.1: SAC (the thesis's) when present, else the first."""
    return _thesis_algo_or_first(list(dict.fromkeys(curves["algo"].astype(str).str.lower())))


def fig_training_curves(curves: pd.DataFrame, out, *, algo: str | None = None,
                        observation: str = "relative",
                        max_available: float | None = None) -> Path:
    """Fig. 5.1: one algorithm's evaluation return over training, mean and band
    over seeds (each seed faint)."""
    df = _prepare_curves(curves)
    algo = (algo or main_algo(df)).lower()
    sel = df[(df["algo"] == algo) & (df["observation"] == observation)]
    if sel.empty:
        raise ValueError(f"fig 5.1: no curves for algo={algo!r}, observation={observation!r}")
    fig = _new_figure()
    ax = fig.add_subplot()
    _draw_curves(ax, {algo: sel}, {algo: _colors([algo])[algo]}, seeds_faint=True)
    _curve_axes(ax, max_available, short_run_note(sel))
    ax.set_title(f"{_label(algo)} average return over training ({observation} observations)")
    return _save(fig, out)


def fig_return_vs_wall_time(runs: dict[str, pd.DataFrame], out, *, max_available: float,
                            budget_s: float | None = None) -> Path:
    """Training evaluation as % of max available against wall time, one line per run
    (``{label: curves}``, curves with a ``wall_s`` column; mean over seeds at each
    evaluation). ``max_available`` is the mean max available of the training
    evaluation's episodes; ``budget_s`` draws a vertical line (a time budget)."""
    fig = _new_figure()
    ax = fig.add_subplot()
    colors = _colors(list(runs))
    for label, df in runs.items():
        require_columns(df, ["step", "eval_return", "wall_s"], f"run {label!r}")
        g = df.groupby("step").agg(ret=("eval_return", "mean"), wall=("wall_s", "max"))
        ax.plot(g["wall"] / 60.0, 100.0 * g["ret"] / max_available, color=colors[label],
                lw=1.8, label=label)
    if budget_s is not None:
        ax.axvline(budget_s / 60.0, color="k", lw=0.8, ls="--")
        ax.text(budget_s / 60.0, 1.0, f" {budget_s / 60:.0f} min",
                transform=ax.get_xaxis_transform(), va="top", fontsize=8)
    ax.set_xlabel("wall time (minutes, compilation included)")
    ax.set_ylabel("training evaluation (% of max available)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Training evaluation against wall time")
    return _save(fig, out)


def fig_algorithm_comparison(curves: pd.DataFrame, out, *, observation: str = "relative",
                             max_available: float | None = None,
                             labels: dict[str, str] | None = None) -> Path:
    """Fig. 5.8: every algorithm's training curve (mean and band over seeds);
    ``labels`` names algorithms otherwise (:func:`untrained_labels`)."""
    df = _prepare_curves(curves)
    df = df[df["observation"] == observation]
    algos = _ordered(df["algo"].unique())
    if len(algos) < 2:
        raise ValueError(f"fig 5.8: needs curves of at least 2 algorithms with {observation} "
                         f"observations, found {algos}")
    fig = _new_figure()
    ax = fig.add_subplot()
    _draw_curves(ax, {a: df[df["algo"] == a] for a in algos}, _colors(algos), seeds_faint=False,
                 labels=labels)
    _curve_axes(ax, max_available, short_run_note(df))
    ax.set_title("Learning algorithms compared on the final MDP")
    return _save(fig, out)


def fig_observation_ablation(curves: pd.DataFrame, out, *, algo: str | None = None,
                             max_available: float | None = None) -> Path:
    """Fig. 5.9: one algorithm trained on relative vs absolute observations."""
    df = _prepare_curves(curves)
    if algo is None:
        both = [a for a, g in df.groupby("algo") if {"relative", "absolute"} <= set(g.observation)]
        if not both:
            raise ValueError("fig 5.9: needs one algorithm with curves for both relative and "
                             "absolute observations")
        algo = _thesis_algo_or_first(both)
    sel = df[df["algo"] == algo.lower()]
    groups = {o: sel[sel["observation"] == o] for o in ("relative", "absolute")}
    if any(g.empty for g in groups.values()):
        raise ValueError(f"fig 5.9: algo {algo!r} lacks relative or absolute curves")
    fig = _new_figure()
    ax = fig.add_subplot()
    named = {f"{o} positions": g for o, g in groups.items()}
    _draw_curves(ax, named, _colors(list(named)), seeds_faint=False)
    _curve_axes(ax, max_available, short_run_note(sel))
    ax.set_title(f"{_label(algo)}: relative vs absolute target positions in the observation")
    return _save(fig, out)


# ---------------------------------------------------------------------------
# evaluation figures (5.2, 5.5, 5.6, 5.7)
# ---------------------------------------------------------------------------
def _prepare_episodes(episodes: pd.DataFrame, what: str) -> pd.DataFrame:
    require_columns(episodes, ["policy", "num_targets", "budget", "return", "max_available"], what)
    df = episodes.copy()
    df["policy"] = df["policy"].astype(str)
    return df


def fig_policy_comparison(episodes: pd.DataFrame, out, *,
                          labels: dict[str, str] | None = None) -> Path:
    """Fig. 5.2: mean return per policy with 1 s.d. error bars, the mean maximum
    available reward marked, and each policy's % of it. The s.d. is over the episodes
    with ddof=0, as in ``summary.json`` and the report's table (so the two print the
    same number). ``labels`` names policies otherwise (:func:`untrained_labels`)."""
    df = _prepare_episodes(episodes, "fig 5.2")
    pols = _ordered(df["policy"].unique())
    cols = _colors(pols)
    stats = df.groupby("policy").agg(mean=("return", "mean"),
                                     sd=("return", lambda r: r.std(ddof=0)),
                                     n=("return", "size"), avail=("max_available", "mean"))
    fig = _new_figure(max(5.5, 1.3 * len(pols) + 3), 4.8)
    ax = fig.add_subplot()
    x = np.arange(len(pols))
    means = stats.loc[pols, "mean"].to_numpy()
    sds = np.nan_to_num(stats.loc[pols, "sd"].to_numpy())
    ax.bar(x, means, yerr=sds, capsize=6, color=[cols[p] for p in pols], width=0.6,
           edgecolor="k", lw=0.6, error_kw={"lw": 1.2})
    avail = float(df["max_available"].mean())
    ax.axhline(avail, color="k", ls="--", lw=1.2)
    ax.annotate(f"mean max available {avail:.1f}", (0.01, avail), va="bottom", ha="left",
                xycoords=("axes fraction", "data"), textcoords="offset points", xytext=(0, 3),
                fontsize=9)
    ticks = []
    for p in pols:
        pct = 100 * stats.loc[p, "mean"] / stats.loc[p, "avail"]
        sd = 0.0 if np.isnan(stats.loc[p, "sd"]) else stats.loc[p, "sd"]
        ticks.append(f"{_label(p, labels)}\n{stats.loc[p, 'mean']:.1f} ± {sd:.1f}\n"
                     f"{pct:.1f}% of max")
    ax.set_xticks(x, ticks)
    ax.set_ylabel("episode return")
    n = int(stats["n"].min())
    ax.set_title(f"Policy comparison ({n} episodes each; error bars: 1 s.d. over episodes, "
                 "ddof=0)")
    ax.set_ylim(0, max(avail * 1.12, float(np.max(means + sds)) * 1.05))
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, out)


def fig_return_by_targets(episodes: pd.DataFrame, out, *,
                          labels: dict[str, str] | None = None) -> Path:
    """Fig. 5.5: mean return by number of targets, one bar per policy
    (error bars 1 s.d. over episodes, ddof=0 as in fig. 5.2 and the report's table);
    ``labels`` names policies otherwise (:func:`untrained_labels`)."""
    df = _prepare_episodes(episodes, "fig 5.5")
    pols = _ordered(df["policy"].unique())
    cols = _colors(pols)
    ms = sorted(int(m) for m in df["num_targets"].unique())
    fig = _new_figure(_grouped_width(df))
    ax = fig.add_subplot()
    w = 0.8 / len(pols)
    top = 0.0
    for j, p in enumerate(pols):
        g = df[df["policy"] == p].groupby("num_targets")["return"]
        mean, sd = g.mean().reindex(ms), g.std(ddof=0).reindex(ms).fillna(0)
        top = max(top, float(np.nanmax((mean + sd).to_numpy())))
        xs = np.arange(len(ms)) + (j - (len(pols) - 1) / 2) * w
        ax.bar(xs, mean, width=w * 0.95, yerr=sd, capsize=3, color=cols[p], edgecolor="k",
               lw=0.5, label=_label(p, labels), error_kw={"lw": 1.0})
    ax.set_xticks(np.arange(len(ms)), [str(m) for m in ms])
    ax.set_xlabel("number of targets M")
    ax.set_ylabel("episode return")
    ax.set_title("Return by number of targets (error bars: 1 s.d. over episodes, ddof=0)")
    ax.set_ylim(0, 1.2 * top if top > 0 else 1.0)  # room for the legend
    ax.grid(axis="y", alpha=0.3)
    ax.legend(ncol=min(4, len(pols)))
    return _save(fig, out)


def _grouped_width(df: pd.DataFrame) -> float:
    """Figure width (inches) for one bar or box per (policy, number of targets)."""
    n = df["policy"].nunique() * df["num_targets"].nunique()
    return float(np.clip(2.5 + 0.3 * n, 7.5, 16.0))


def _per_target_values(df: pd.DataFrame, kind: str) -> pd.DataFrame:
    """Long table (policy, num_targets, value) with one row per (episode, target in use):
    kind "fraction" = obs_count / budget, "share" = obs_count / sum of the episode's
    obs_counts (episodes with no observation at all are left out)."""
    cols = _obs_cols(df)
    counts = df[cols].to_numpy(float)
    m = df["num_targets"].to_numpy(int)
    used = np.arange(len(cols))[None, :] < m[:, None]
    if kind == "fraction":
        vals = counts / df["budget"].to_numpy(float)[:, None]
        keep = used
    else:
        tot = np.where(used, counts, 0).sum(axis=1)
        vals = counts / np.maximum(tot, 1)[:, None]
        keep = used & (tot > 0)[:, None]
    rows, cols_ = np.nonzero(keep)
    return pd.DataFrame({"policy": df["policy"].to_numpy()[rows], "num_targets": m[rows],
                         "value": vals[rows, cols_]})


def _quartile_boxes(ax, long: pd.DataFrame, pols: list[str]) -> None:
    cols = _colors(pols)
    ms = sorted(int(v) for v in long["num_targets"].unique())
    w = 0.8 / len(pols)
    for j, p in enumerate(pols):
        data, pos = [], []
        for i, m in enumerate(ms):
            v = long[(long["policy"] == p) & (long["num_targets"] == m)]["value"].to_numpy()
            if len(v):
                data.append(v)
                pos.append(i + (j - (len(pols) - 1) / 2) * w)
        if not data:
            continue
        # boxes: quartiles; whiskers: 5th and 95th percentiles (no outlier dots)
        bp = ax.boxplot(data, positions=pos, widths=w * 0.85, whis=(5, 95), patch_artist=True,
                        showmeans=True, manage_ticks=False, showfliers=False,
                        meanprops={"marker": "D", "markerfacecolor": "white",
                                   "markeredgecolor": "k", "markersize": 4},
                        medianprops={"color": "k", "lw": 1.4})
        for b in bp["boxes"]:
            b.set_facecolor(cols[p])
            b.set_alpha(0.85)
        ax.plot([], [], "s", color=cols[p], ms=9, label=_label(p))
    for i, m in enumerate(ms):  # the even split 1/M
        ax.hlines(1.0 / m, i - 0.45, i + 0.45, colors="k", linestyles=":", lw=1.3)
    ax.plot([], [], "k:", label="even split 1/M")
    ax.plot([], [], "D", mfc="white", mec="k", ms=4, ls="", label="mean")
    ax.set_xticks(np.arange(len(ms)), [str(m) for m in ms])
    ax.set_xlim(-0.6, len(ms) - 0.4)
    ax.set_xlabel("number of targets M")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=min(5, len(pols) + 2),
              frameon=False)


def _per_target_boxes(episodes: pd.DataFrame, out, fig: str, column: str, ylabel: str,
                      title: str) -> Path:
    """Figs. 5.6/5.7: one per-target quantity as quartile boxes by number of
    targets, one box per policy."""
    df = _prepare_episodes(episodes, fig)
    long = _per_target_values(df, column)
    if long.empty:
        raise ValueError(f"{fig}: no episode observed any target")
    f = _new_figure(_grouped_width(df))
    ax = f.add_subplot()
    _quartile_boxes(ax, long, _ordered(df["policy"].unique()))
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\n(boxes: quartiles; whiskers: 5th-95th percentiles)")
    return _save(f, out)


def fig_looking_fraction(episodes: pd.DataFrame, out) -> Path:
    """Fig. 5.6: fraction of the episode each target was in view (obs_count / B),
    quartile boxes by number of targets, one box per policy."""
    return _per_target_boxes(episodes, out, "fig 5.6", "fraction",
                             "fraction of the episode with the target in view",
                             "Fraction of the episode spent looking at each target")


def fig_observation_share(episodes: pd.DataFrame, out) -> Path:
    """Fig. 5.7: each target's share of the episode's observations, quartile boxes
    by number of targets, one box per policy."""
    return _per_target_boxes(episodes, out, "fig 5.7", "share",
                             "share of the episode's observations",
                             "Share of all observations that each target received")


# ---------------------------------------------------------------------------
# paths (5.3, 5.4)
# ---------------------------------------------------------------------------
def _class_color(c: int) -> tuple[float, float, float]:
    from reload.render.icons import class_color

    return tuple(v / 255 for v in class_color(c))


def fig_episode_path(path: np.ndarray, targets: np.ndarray, num_targets: int, budget: int, out,
                     *, params: SimParams | None = None, policy: str = "",
                     episode_return: float | None = None, title: str | None = None,
                     obs_count: Sequence[int] | None = None,
                     final_entropy: Sequence[float] | None = None) -> Path:
    """Figs. 5.3 / 5.4: one finished episode. ``path`` (>= B+1, 3) holds x, y,
    heading after each step (row 0 = start), ``targets`` (T, 4) x, y, facing,
    class. The path is coloured by step; the robot's start and end poses and its
    final field of view are drawn. ``obs_count`` / ``final_entropy`` (per target,
    from episodes.csv) are added to the target labels when given."""
    p = params or SimParams()
    path = np.asarray(path, float)[: int(budget) + 1]
    targets = np.asarray(targets, float)
    m = int(num_targets)
    if path.ndim != 2 or path.shape[1] < 2 or len(path) < 2:
        raise ValueError(f"fig 5.3/5.4: path must be (steps, 3), got {path.shape}")
    fig = _new_figure(6.8, 6.0)
    ax = fig.add_subplot()
    size = p.world_size
    ax.add_patch(Rectangle((0, 0), size, size, fill=False, lw=1.5, ec="k"))
    # final field of view, faint
    x, y, h = path[-1, 0], path[-1, 1], path[-1, 2] if path.shape[1] > 2 else 0.0
    reach = 2 * size
    a0, a1 = np.deg2rad(h - p.fov / 2), np.deg2rad(h + p.fov / 2)
    ax.add_patch(Polygon([(x, y), (x + reach * np.cos(a0), y + reach * np.sin(a0)),
                          (x + reach * np.cos(a1), y + reach * np.sin(a1))], closed=True,
                         fc="#ffe680", ec="none", alpha=0.45, zorder=0,
                         label=f"final field of view ({p.fov:g}°)"))
    for i in range(m):
        tx, ty, facing, c = targets[i]
        c = int(c)
        col = _class_color(c)
        ax.add_patch(Circle((tx, ty), p.target_radius, fc=col, ec="k", lw=1, alpha=0.85,
                            zorder=2))
        f = np.deg2rad(facing)
        ax.add_patch(FancyArrow(tx + p.target_radius * np.cos(f), ty + p.target_radius * np.sin(f),
                                0.9 * p.target_radius * np.cos(f),
                                0.9 * p.target_radius * np.sin(f), width=3, head_width=14,
                                head_length=12, length_includes_head=True, color="k", zorder=3))
        lab = f"{i}: {p.class_names[c]}"
        if obs_count is not None:
            lab += f"\n{int(obs_count[i])} obs."
            if final_entropy is not None:
                lab += f", H̄ {float(final_entropy[i]):.2f}"
        ax.annotate(lab, (tx, ty - p.target_radius), textcoords="offset points",
                    xytext=(0, -4), ha="center", va="top", fontsize=8.5, zorder=9,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": col, "alpha": 0.9})
    pts = path[:, :2]
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    lc = LineCollection(segs, cmap="viridis", lw=2.2, zorder=5)
    lc.set_array(np.arange(len(segs)))
    ax.add_collection(lc)
    cb = fig.colorbar(lc, ax=ax, shrink=0.8, pad=0.02)
    cb.set_label("step")
    ax.add_patch(Circle(pts[0], p.robot_radius, fill=False, ec="#1f3c99", lw=1.5, ls="--",
                        zorder=6, label="robot start"))
    ax.add_patch(Circle(pts[-1], p.robot_radius, fc="#1f3c99", ec="k", alpha=0.45, zorder=6,
                        label="robot end"))
    ax.add_patch(FancyArrow(x, y, 0.9 * p.robot_radius * np.cos(np.deg2rad(h)),
                            0.9 * p.robot_radius * np.sin(np.deg2rad(h)), width=4,
                            head_width=14, head_length=10, length_includes_head=True,
                            color="white", zorder=7))
    ax.set_xlim(-5, size + 5)
    ax.set_ylim(-5, size + 5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (world units)")
    ax.set_ylabel("y (world units)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=9, frameon=False)
    if title is None:
        who = f"{_label(policy)}: " if policy else ""
        title = f"{who}finished episode path, {m} target{'s' if m != 1 else ''}, budget {budget}"
        if episode_return is not None:
            title += f"\nreturn {episode_return:.0f}"
            title += f" ({100 * episode_return / (p.reward_scale * (1 - p.reference_min_entropy) * budget):.0f}% of max available)"  # noqa: E501
    ax.set_title(title)
    return _save(fig, out)


# ---------------------------------------------------------------------------
# 4.3: confidence histogram
# ---------------------------------------------------------------------------
def fig_confidence_histogram(mean_confidence: np.ndarray, true_class: Sequence[int], out, *,
                             class_names: Sequence[str] | None = None,
                             obs_count: Sequence[int] | None = None,
                             title: str = "Target confidence distributions") -> Path:
    """Fig. 4.3: for each target, its mean detector confidence per class
    (``prob_sum / obs_count``), the true class highlighted."""
    mc = np.atleast_2d(np.asarray(mean_confidence, float))
    true = np.atleast_1d(np.asarray(true_class, int))
    m, n = mc.shape
    if len(true) != m:
        raise ValueError(f"fig 4.3: {m} confidence rows but {len(true)} true classes")
    names = list(class_names or SimParams(num_classes=n).class_names)
    fig = _new_figure(7.5, 1.2 + 1.7 * m)
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        row = np.nan_to_num(mc[i])
        colors = [_class_color(c) if c == true[i] else (0.7, 0.7, 0.72) for c in range(n)]
        ax.bar(np.arange(n), row, color=colors, edgecolor="k", lw=0.5)
        for c in range(n):
            if row[c] >= 0.02:
                ax.text(c, row[c] + 0.02, f"{row[c]:.2f}", ha="center", va="bottom", fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_yticks([0, 0.5, 1])
        ax.set_ylabel("mean conf.")
        seen = "" if obs_count is None else f", {int(obs_count[i])} observations"
        note = "" if np.isfinite(mc[i]).all() else " (never seen)"
        ax.set_title(f"Target {i} (true class: {names[true[i]]}{seen}){note}", fontsize=10,
                     loc="left")
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(np.arange(n), names, rotation=30, ha="right")
    axes[-1].set_xlabel("class")
    fig.suptitle(title)
    return _save(fig, out)


# ---------------------------------------------------------------------------
# plot_all
# ---------------------------------------------------------------------------
def plot_all(results_dir, out_dir=None, *, params: SimParams | None = None,
             confidence_seed: int = 0) -> dict[str, Path | str]:
    """Draw every figure the results below ``results_dir`` allow, into ``out_dir``
    (default ``results_dir/figures``). Returns ``{figure: Path of the PNG}`` for the
    figures drawn and ``{figure: "skipped: reason"}`` for the others (figure keys as
    in :data:`FIGURES`; a PDF lies beside every PNG). Fig. 4.3 needs no results: it
    comes from a simulated hand-crafted episode of seed ``confidence_seed``."""
    p = params or SimParams()
    out = Path(out_dir) if out_dir is not None else Path(results_dir) / "figures"
    episodes, curves, path_sets = find_results(results_dir)
    res: dict[str, Path | str] = {}

    def attempt(name, fn):
        try:
            res[name] = fn(out / FIGURES[name])
        except (ValueError, KeyError) as e:  # inputs that do not allow this figure
            res[name] = f"skipped: {e}"

    from reload.render.episodes import confidence_example

    ex = confidence_example(p, seed=confidence_seed)
    attempt("fig4_3", lambda o: fig_confidence_histogram(
        ex["mean_confidence"], ex["true_class"], o, class_names=p.class_names,
        obs_count=ex["obs_count"],
        title=f"Target confidence distributions ({_label(ex['policy'])} policy, one episode)"))

    avail = float(episodes["max_available"].mean()) if episodes is not None else None
    untrained = untrained_labels(curves)  # as the report labels them
    if curves is None:
        for k in ("fig5_1", "fig5_8", "fig5_9"):
            res[k] = f"skipped: no curves.csv below {results_dir}"
    else:
        attempt("fig5_1", lambda o: fig_training_curves(curves, o, max_available=avail))
        attempt("fig5_8", lambda o: fig_algorithm_comparison(curves, o, max_available=avail,
                                                             labels=untrained))
        attempt("fig5_9", lambda o: fig_observation_ablation(curves, o, max_available=avail))

    if episodes is None:
        for k in ("fig5_2", "fig5_5", "fig5_6", "fig5_7"):
            res[k] = f"skipped: no episodes.csv below {results_dir}"
    else:
        attempt("fig5_2", lambda o: fig_policy_comparison(episodes, o, labels=untrained))
        attempt("fig5_5", lambda o: fig_return_by_targets(episodes, o, labels=untrained))
        attempt("fig5_6", lambda o: fig_looking_fraction(episodes, o))
        attempt("fig5_7", lambda o: fig_observation_share(episodes, o))

    for key, m in (("fig5_3", 3), ("fig5_4", 2)):
        if not path_sets:
            res[key] = f"skipped: no paths.npz below {results_dir}"
            continue
        found = None
        for item in pick_path_set(path_sets):
            nt = np.asarray(item["num_targets"])
            idx = np.nonzero(nt == m)[0]
            if len(idx):
                found = (item, int(idx[0]))
                break
        if found is None:
            res[key] = f"skipped: no recorded episode with {m} targets in any paths.npz"
            continue
        item, i = found
        row = item["rows"]
        r = oc = fe = None
        if row is not None and i in row.index:
            r = float(row.loc[i, "return"])
            oc = [row.loc[i, f"obs_count_{j}"] for j in range(m) if f"obs_count_{j}" in row]
            fe = [row.loc[i, f"final_entropy_{j}"] for j in range(m)
                  if f"final_entropy_{j}" in row]
            oc = oc if len(oc) == m else None
            fe = fe if len(fe) == m else None
        attempt(key, lambda o, item=item, i=i, r=r, oc=oc, fe=fe: fig_episode_path(
            item["paths"][i], item["targets"][i], int(item["num_targets"][i]),
            int(item["budget"][i]), o, params=item["params"] or p, policy=str(item["policy"]),
            episode_return=r,
            obs_count=oc, final_entropy=fe))
    return {k: res[k] for k in FIGURES if k in res}
